//! Progress of a long run (`uam sim`, `uam run`): simulated time, speed and ETA.
//!
//! On a terminal a bar (indicatif, on stderr) once the run has lasted a few seconds; without
//! one a plain line every half minute, so short runs (every test) print nothing and a long
//! one's log holds a handful of lines.

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

/// Wall time before anything is shown: a run shorter than this stays quiet.
const QUIET: Duration = Duration::from_secs(3);
/// Wall time between two plain lines (no terminal).
const PLAIN_EVERY: Duration = Duration::from_secs(30);

pub struct Progress {
    what: &'static str,
    total_ticks: u64,
    period_s: f64,
    t0: Instant,
    ticks: u64,
    bar: Option<ProgressBar>,
    tty: bool,
    last_line: Option<Instant>,
    /// When the first tick was reported, and which: speed is measured from there, not from
    /// the processes' start-up.
    first: Option<(Instant, u64)>,
}

impl Progress {
    /// `total_ticks` control periods of `period_ns` each; `what` prefixes the plain lines.
    pub fn new(what: &'static str, total_ticks: u64, period_ns: u64) -> Progress {
        Progress {
            what,
            total_ticks: total_ticks.max(1),
            period_s: period_ns as f64 * 1e-9,
            t0: Instant::now(),
            ticks: 0,
            bar: None,
            tty: std::io::stderr().is_terminal(),
            last_line: None,
            first: None,
        }
    }

    /// `ticks` periods done so far (call as often as convenient).
    pub fn update(&mut self, ticks: u64) {
        self.ticks = ticks.min(self.total_ticks);
        if self.first.is_none() && ticks > 0 {
            self.first = Some((Instant::now(), self.ticks));
        }
        if self.t0.elapsed() < QUIET {
            return;
        }
        let (since, from) = self.first.unwrap_or((self.t0, 0));
        let msg = self.message(since.elapsed().as_secs_f64(), from);
        if self.tty {
            let bar = self.bar.get_or_insert_with(|| {
                let b = ProgressBar::new(self.total_ticks);
                if let Ok(s) = ProgressStyle::with_template("{bar:30} {msg}") {
                    b.set_style(s);
                }
                b
            });
            bar.set_position(self.ticks);
            bar.set_message(msg);
        } else if self.last_line.is_none_or(|t| t.elapsed() >= PLAIN_EVERY) {
            self.last_line = Some(Instant::now());
            errln!("{}: {msg}", self.what);
        }
    }

    /// "12.3 / 3600.0 s simulated, 31.2x real time, ETA 1m54s".
    /// `wall_s` seconds after tick `from`.
    fn message(&self, wall_s: f64, from: u64) -> String {
        let sim = self.ticks as f64 * self.period_s;
        let total = self.total_ticks as f64 * self.period_s;
        let speed = self.ticks.saturating_sub(from) as f64 * self.period_s / wall_s.max(1e-9);
        let eta = if speed > 0.0 {
            hms((total - sim) / speed)
        } else {
            "?".into()
        };
        format!("{sim:.1} / {total:.1} s simulated, {speed:.1}x real time, ETA {eta}")
    }

    /// Clears the bar (the run's own summary follows).
    pub fn finish(self) {
        if let Some(b) = self.bar {
            b.finish_and_clear();
        }
    }
}

/// Seconds as `1h02m03s`, `2m03s` or `3s`.
fn hms(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    match (s / 3600, s / 60 % 60, s % 60) {
        (0, 0, sec) => format!("{sec}s"),
        (0, m, sec) => format!("{m}m{sec:02}s"),
        (h, m, sec) => format!("{h}h{m:02}m{sec:02}s"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eta_and_speed_read_as_expected() {
        assert_eq!(hms(3723.4), "1h02m03s");
        assert_eq!(hms(63.0), "1m03s");
        assert_eq!(hms(-1.0), "0s");
        let mut p = Progress::new("t", 3_600_000, 1_000_000);
        p.ticks = 36_000;
        // 36 s simulated in 2 s of wall: 18x, the other 3564 s take 198 s.
        assert_eq!(
            p.message(2.0, 0),
            "36.0 / 3600.0 s simulated, 18.0x real time, ETA 3m18s"
        );
    }
}
