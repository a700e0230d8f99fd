//! `uam top` headless: a realtime run's three stats services are read by the same feed the
//! terminal UI uses, one frame is drawn on ratatui's test backend, and the panels show the
//! figures the services published (instance, pids, the plant's tick count, a UAM's pose);
//! `uam top --once INSTANCE` prints the same panels; the run's last message marks it ended.

use crate::support;

use std::time::{Duration, Instant};

use support::*;
use uam::top::{render_text, Feed};
use uam_msg::Process;

#[test]
fn top_shows_what_the_stats_services_publish() {
    let _rt = support::realtime_alone();
    let inst = instance("top");
    let out = out_dir("top");
    let run = spawn(&[
        "run",
        "--mode",
        "realtime",
        "--no-rt",
        "--duration",
        "3",
        "--no-plot",
        "--instance",
        &inst,
        "--out",
        out.to_str().unwrap(),
    ]);
    let pids = ["uam-plant", "uam-leader", "uam-follower"].map(|n| pid_of(&out, n) as u32);
    let mut feed = Feed::open(&inst).unwrap();
    // Every process reports, and the plant has run a while (its window is full of ticks).
    let until = Instant::now() + Duration::from_secs(20);
    let ready = |f: &Feed| {
        f.seen.iter().all(Option::is_some)
            && f.seen[0].is_some_and(|s| s.msg.ticks > 500 && s.msg.lateness.n > 100)
    };
    while !ready(&feed) && Instant::now() < until {
        feed.poll().unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(ready(&feed), "not every process reported: {:?}", feed.seen);
    let now = uam_rt::now_ns();
    let text = render_text(&feed, now, 160, 14);
    let plant = feed.seen[Process::Plant as usize].unwrap().msg;
    for (p, pid) in Process::ALL.into_iter().zip(pids) {
        let m = feed.seen[p as usize].unwrap().msg;
        assert_eq!(m.pid, pid, "{} published another pid", p.name());
        let row = text
            .lines()
            .find(|l| l.contains(&format!("│{:<8} {pid} ", p.name())))
            .unwrap_or_else(|| panic!("no {} row with pid {pid}:\n{text}", p.name()));
        assert!(row.contains(" live "), "{row}");
        assert!(
            row.contains(&format!(" {} ", m.ticks)),
            "ticks {}: {row}",
            m.ticks
        );
    }
    assert!(
        text.contains(&format!("instance {inst} · realtime")),
        "{text}"
    );
    // The plant's last-second lateness and the leader's height as the service gave them.
    let w = plant.lateness;
    assert!(
        w.p50_ns <= w.p99_ns && w.p99_ns <= w.max_ns && w.max_ns > 0,
        "{w:?}"
    );
    // Whole, however loaded the machine (its figures then have five or six digits).
    let late = uam::top::view::window(&w);
    assert!(
        text.contains(&format!(" {late} ")),
        "lateness {late} not shown:\n{text}"
    );
    let leader = plant.uam[0];
    // Study I starts at hover, 2 m up; the leader holds it within centimetres at first.
    assert!(
        (leader.position[2] - 2.0).abs() < 0.1,
        "{:?}",
        leader.position
    );
    let z = format!("{:+.3}", leader.position[2]);
    assert!(
        text.lines()
            .any(|l| l.starts_with("│leader ") && l.contains(&z)),
        "leader z {z} not in the UAMs panel:\n{text}"
    );
    // The binary's one-frame mode reads the same services.
    let o = uam(&["top", "--once", &inst]);
    check(&o, "uam top --once");
    let once = String::from_utf8_lossy(&o.stdout);
    assert!(once.contains(&format!("instance {inst}")), "{once}");
    assert!(once.contains(&format!(" {} ", pids[0])), "{once}");
    // The run completes with a monitor connected, and its last message says it ended.
    let o = run.wait_with_output().unwrap();
    check(&o, "uam run with uam top attached");
    std::thread::sleep(Duration::from_millis(100));
    feed.poll().unwrap();
    assert!(feed.ended(uam_rt::now_ns()), "{:?}", feed.seen);
    drop(feed);
    let _ = uam_node::release_instance(&inst);
    let _ = std::fs::remove_dir_all(&out);
}
