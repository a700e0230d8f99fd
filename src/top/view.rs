//! What `uam top` draws from a [`Feed`]: a header line, the three loops (last-second lateness
//! and compute, whole-run counters) and the two UAMs as the plant sees them (pose, wrench,
//! failsafe, rotor saturation). A pure function of the feed and the time, so a test draws it.

use ratatui::backend::TestBackend;
use ratatui::layout::{Constraint, Layout};
use ratatui::style::{Modifier, Style};
use ratatui::text::Line;
use ratatui::widgets::{Block, Paragraph, Row, Table};
use ratatui::{Frame, Terminal};
use uam_msg::{live_flags, stats_flags, Process, Role, StatsV1, UamLiveV1, WindowV1};

use super::feed::{Feed, Seen, STALE_NS};

/// A duration in µs in at most six characters, so that three of them fit their column: one
/// decimal below 1 ms, whole µs below 1 s, seconds above (a loaded machine's lateness reaches
/// tens of milliseconds, and a cut-off figure reads as another number).
fn us(ns: u64) -> String {
    let us = ns as f64 * 1e-3;
    if us < 999.95 {
        format!("{us:.1}")
    } else if us < 999_999.5 {
        format!("{us:.0}")
    } else {
        format!("{:.2}s", us * 1e-6)
    }
}

/// `p50/p99/max` in µs, or `-` when the window is empty (lockstep has no lateness).
pub fn window(w: &WindowV1) -> String {
    if w.n == 0 {
        "-".into()
    } else {
        format!("{}/{}/{}", us(w.p50_ns), us(w.p99_ns), us(w.max_ns))
    }
}

fn state(s: &Option<Seen>, now_ns: u64) -> &'static str {
    match s {
        None => "waiting",
        Some(s) if s.msg.flags & stats_flags::ENDED != 0 => "ended",
        Some(s) if now_ns.saturating_sub(s.at_ns) > STALE_NS => "stale",
        Some(_) => "live",
    }
}

/// Roll, pitch, yaw (Z-Y-X), degrees, of a unit quaternion (w, x, y, z).
fn rpy_deg(q: &[f64; 4]) -> [f64; 3] {
    let [w, x, y, z] = *q;
    let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
    let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    [roll, pitch, yaw].map(f64::to_degrees)
}

fn v3(v: &[f64], prec: usize) -> String {
    format!("{:+.p$} {:+.p$} {:+.p$}", v[0], v[1], v[2], p = prec)
}

fn header(feed: &Feed, now_ns: u64) -> Line<'static> {
    let newest = feed.seen.iter().flatten().map(|s| &s.msg).next();
    let mut text = format!("uam top · instance {}", feed.instance);
    if let Some(m) = newest {
        let mode = if m.flags & stats_flags::LOCKSTEP != 0 {
            "lockstep"
        } else {
            "realtime"
        };
        let plant = feed.seen[Process::Plant as usize].map(|s| s.msg);
        let sim = plant.map_or(m.sim_time_ns, |p| p.sim_time_ns);
        text += &format!(
            " · {mode} · period {:.3} ms · sim t {:.3} s · up {:.1} s",
            m.period_ns as f64 * 1e-6,
            sim as f64 * 1e-9,
            now_ns.saturating_sub(m.start_ns) as f64 * 1e-9,
        );
    } else {
        text += " · waiting for the stats services";
    }
    if feed.rejected > 0 {
        text += &format!(" · {} invalid stats messages", feed.rejected);
    }
    for (name, pid) in &feed.beside {
        text += &format!(" · {name} {pid}");
    }
    text += " · q quits";
    Line::styled(text, Style::default().add_modifier(Modifier::BOLD))
}

fn loop_row(p: Process, s: &Option<Seen>, now_ns: u64) -> Row<'static> {
    let name = p.name().to_string();
    let st = state(s, now_ns).to_string();
    let Some(Seen { msg: m, .. }) = s else {
        return Row::new(vec![name, "-".into(), st]);
    };
    let misses = if p == Process::Plant {
        format!("{}/{}", m.deadline_misses, m.deadline_checks)
    } else {
        "-".into()
    };
    let hold = if p == Process::Plant {
        "-".to_string()
    } else {
        let u = &m.uam[if p == Process::Leader { 0 } else { 1 }];
        let now = if u.flags & live_flags::FAILSAFE != 0 {
            "HOLD"
        } else {
            "ok"
        };
        format!("{now} {}", u.failsafe_entries)
    };
    Row::new(vec![
        name,
        m.pid.to_string(),
        st,
        m.ticks.to_string(),
        window(&m.lateness),
        window(&m.compute),
        format!("{}/{}", m.overruns, m.skipped_cycles),
        format!("{}/{}", m.late_wakes, m.long_computes),
        misses,
        m.rejected.iter().sum::<u64>().to_string(),
        format!("{}/{}", m.sent, m.received),
        hold,
    ])
}

fn uam_row(r: Role, u: &UamLiveV1, plant: &StatsV1) -> Row<'static> {
    let fs = if u.flags & live_flags::FAILSAFE != 0 {
        "FAILSAFE"
    } else {
        "ok"
    };
    // Periods per publication, to show saturation as a share of the last one.
    let per = (plant.window_ns / uam_rt::SLOTS as u64)
        .checked_div(plant.period_ns)
        .unwrap_or(0)
        .max(1);
    Row::new(vec![
        r.name().to_string(),
        v3(&u.position, 3),
        v3(&rpy_deg(&u.quaternion), 1),
        v3(&u.wrench[..3], 2),
        v3(&u.wrench[3..], 3),
        format!("{fs} {}/{}", u.failsafe_entries, u.failsafe_periods),
        format!(
            "{:.0}% ({})",
            100.0 * (u.saturated_window as f64 / per as f64).min(1.0),
            u.saturated_periods
        ),
        u.missing.to_string(),
    ])
}

/// Draws the whole screen.
pub fn draw(f: &mut Frame, feed: &Feed, now_ns: u64) {
    let [top, loops, uams, _] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Length(6),
        Constraint::Length(5),
        Constraint::Min(0),
    ])
    .areas(f.area());
    f.render_widget(Paragraph::new(header(feed, now_ns)), top);

    let bold = Style::default().add_modifier(Modifier::BOLD);
    let rows: Vec<Row> = Process::ALL
        .into_iter()
        .map(|p| loop_row(p, &feed.seen[p as usize], now_ns))
        .collect();
    let widths = [
        Constraint::Length(8),
        Constraint::Length(7),
        Constraint::Length(7),
        Constraint::Length(8),
        Constraint::Length(20),
        Constraint::Length(20),
        Constraint::Length(9),
        Constraint::Length(10),
        Constraint::Length(11),
        Constraint::Length(4),
        Constraint::Length(13),
        Constraint::Length(6),
    ];
    let t = Table::new(rows, widths)
        .header(
            Row::new(vec![
                "process",
                "pid",
                "state",
                "ticks",
                "late p50/99/max",
                "compute µs",
                "ovr/skip",
                "late/long",
                "miss/checks",
                "rej",
                "sent/recv",
                "hold",
            ])
            .style(bold),
        )
        .block(Block::bordered().title(" loops (lateness, compute: µs over the last second) "));
    f.render_widget(t, loops);

    let uam_block = Block::bordered().title(" UAMs (plant) ");
    match feed.seen[Process::Plant as usize] {
        Some(Seen { msg: m, .. }) => {
            let rows: Vec<Row> = Role::ALL
                .into_iter()
                .map(|r| uam_row(r, &m.uam[r.index()], &m))
                .collect();
            let widths = [
                Constraint::Length(8),
                Constraint::Length(22),
                Constraint::Length(19),
                Constraint::Length(22),
                Constraint::Length(22),
                Constraint::Length(14),
                Constraint::Length(10),
                Constraint::Length(7),
            ];
            let t = Table::new(rows, widths)
                .header(
                    Row::new(vec![
                        "uam",
                        "position m",
                        "roll/pitch/yaw °",
                        "gripper force N",
                        "torque N m",
                        "failsafe",
                        "rotor sat",
                        "missing",
                    ])
                    .style(bold),
                )
                .block(uam_block);
            f.render_widget(t, uams);
        }
        None => f.render_widget(Paragraph::new("no plant stats yet").block(uam_block), uams),
    }
}

/// One frame as plain text, `width` x `height` (`uam top --once`, tests).
pub fn render_text(feed: &Feed, now_ns: u64, width: u16, height: u16) -> String {
    // The test backend draws into memory: it cannot fail.
    let Ok(mut term) = Terminal::new(TestBackend::new(width, height)) else {
        return String::new();
    };
    let _ = term.draw(|f| draw(f, feed, now_ns));
    let buf = term.backend().buffer();
    let mut out = String::new();
    for y in 0..buf.area.height {
        let line: String = (0..buf.area.width)
            .map(|x| buf[(x, y)].symbol().to_string())
            .collect();
        out += line.trim_end();
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::us;

    #[test]
    fn durations_fit_six_characters_at_every_magnitude() {
        let cases = [
            (24_600, "24.6"),
            (999_940, "999.9"),
            (999_960, "1000"),
            (19_878_000, "19878"),
            (999_999_000, "999999"),
            (2_500_000_000, "2.50s"),
        ];
        for (ns, text) in cases {
            assert_eq!(us(ns), text);
            assert!(us(ns).chars().count() <= 6);
        }
    }
}
