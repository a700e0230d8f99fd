//! Figures and MCAP logs from a run directory: PNGs are written and non-empty, the MCAP file
//! reads back with the mcap crate with the expected channels and message count.
//!
//! The run directory is synthetic (made by `synthetic_run`) so this test does not depend on the
//! simulator; the same checks apply to a real `uam sim` output directory.

use std::f64::consts::FRAC_PI_2;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use uam::figures::plot_runs;
use uam::mcap_log::{write_mcap, CHANNELS};

mod follow;
mod stream;
mod study;

/// A scratch directory, removed when the test passes and kept for inspection when it fails.
pub(crate) fn tmp(name: &str) -> crate::support::Scratch {
    crate::support::out_dir(name)
}

/// A plausible Study I-like run: leader steps in y then x, follower 1 m behind along -y,
/// first-order responses, a brief saturation burst. `rows` control periods at 1 kHz.
pub fn synthetic_run(dir: &Path, rows: usize, scenario: &str, controller: &str, beta: f64) {
    std::fs::create_dir_all(dir).unwrap();
    let n = 2;
    let h = uam_plant::trajectory::columns(n);
    let mut csv = h.join(",");
    csv.push('\n');
    let dt = 1e-3;
    let tau = 0.4 / beta.max(0.25);
    let mut lp = [0.0, 0.0, 1.0];
    let mut fp = [0.0, -1.0, 1.0];
    let mut lyaw = 0.0;
    let g = 9.81;
    let m_l = 0.5;
    for k in 0..rows {
        let t = k as f64 * dt;
        let dur = rows as f64 * dt;
        let r = [if t > dur / 3.0 { 1.0 } else { 0.0 }, 1.0, 1.0];
        let yaw_r = if t > 2.0 * dur / 3.0 { 0.3 } else { 0.0 };
        let mut lv = [0.0; 3];
        let mut fv = [0.0; 3];
        for i in 0..3 {
            lv[i] = (r[i] - lp[i]) / 0.3;
            lp[i] += lv[i] * dt;
            let target = lp[i] - if i == 1 { 1.0 } else { 0.0 };
            fv[i] = (target - fp[i]) / tau;
            fp[i] += fv[i] * dt;
        }
        lyaw += (yaw_r - lyaw) / 0.5 * dt;
        let stretch = (lp[0] - fp[0]).hypot(lp[1] - fp[1]) - 1.0;
        let internal = 200.0 * stretch + 0.2 * (20.0 * t).sin();
        let roll = -0.2 * lv[1];
        let pitch = 0.2 * lv[0];
        let sat = if (0.3 * dur..0.35 * dur).contains(&t) {
            1.0
        } else {
            0.0
        };
        let fsum = -m_l * g + 0.05 * (7.0 * t).sin();
        let mut row: Vec<f64> = vec![t];
        for (p, v, side) in [(lp, lv, 0.0), (fp, fv, 1.0)] {
            let sign = if side == 0.0 { 1.0 } else { -1.0 };
            row.extend(p);
            row.extend([roll, pitch, lyaw]);
            row.extend(v);
            row.extend([0.1 * (3.0 * t).sin(), 0.05 * (2.0 * t).cos(), 0.0]);
            row.extend([FRAC_PI_2 - roll, 0.1 * (2.0 * t + side).sin()]);
            row.extend([0.3 * (3.0 * t).cos(), 0.2 * (2.0 * t + side).cos()]);
            if side == 0.0 {
                row.extend(r);
                row.push(yaw_r);
            } else {
                row.extend([
                    fp[0] + fv[0] * tau,
                    fp[1] + fv[1] * tau,
                    fp[2] + fv[2] * tau,
                ]);
                row.push(lyaw);
            }
            row.extend([0.3 * sign * v[0], sign * internal, fsum / 2.0]);
            row.extend([0.02 * (5.0 * t).sin(), 0.1 * v[0], 0.01]);
            let base =
                225.0 + 30.0 * v[0].abs() + if sat > 0.0 && side == 0.0 { 500.0 } else { 0.0 };
            row.extend([
                base + 5.0,
                base - 3.0,
                base + 2.0 * (9.0 * t).sin(),
                base - 1.0,
            ]);
            row.push(if side == 0.0 { sat } else { 0.0 });
            row.push(0.0);
        }
        row.extend([
            (lp[0] + fp[0]) / 2.0,
            (lp[1] + fp[1]) / 2.0,
            (lp[2] + fp[2]) / 2.0 - 0.3,
        ]);
        row.extend([internal, fsum, -m_l * g]);
        assert_eq!(row.len(), h.len());
        let line: Vec<String> = row.iter().map(|v| format!("{v}")).collect();
        let _ = writeln!(csv, "{}", line.join(","));
    }
    std::fs::write(dir.join("trajectory.csv"), csv).unwrap();
    let summary = serde_json::json!({
        "scenario": scenario,
        "controller": controller,
        "object": "rigid",
        "beta": beta,
        "diverged": false,
        "saturation_fraction": 0.05,
        "leader": {"rms_position_error_m": 0.21, "max_position_error_m": 1.0},
        "follower": {"rms_position_error_m": 0.05, "max_position_error_m": 0.2},
        "formation_rms_m": 0.02,
        "internal_force_rms_n": 1.5,
        "force_sum_error_max_n": 0.05,
        "wall_s": 0.1,
        "realtime_factor": 30.0,
    });
    std::fs::write(
        dir.join("summary.json"),
        serde_json::to_string_pretty(&summary).unwrap(),
    )
    .unwrap();
}

fn assert_pngs(files: &[PathBuf], at_least: usize) {
    assert!(
        files.len() >= at_least,
        "{} figures: {files:?}",
        files.len()
    );
    for f in files {
        let bytes = std::fs::read(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        assert!(
            bytes.len() > 5_000,
            "{} is only {} bytes",
            f.display(),
            bytes.len()
        );
        assert_eq!(
            &bytes[..8],
            b"\x89PNG\r\n\x1a\n",
            "{} is not a PNG",
            f.display()
        );
    }
}

#[test]
fn plot_writes_non_empty_pngs_for_one_run_and_overlays() {
    let root = tmp("plot");
    let a = root.join("model");
    let b = root.join("baseline");
    synthetic_run(&a, 3000, "study2", "model", 1.0);
    synthetic_run(&b, 3000, "study2", "baseline", 0.5);

    let figs = plot_runs(std::slice::from_ref(&a), &root.join("unused")).unwrap();
    assert_pngs(&figs, 7);
    assert!(
        figs.iter().all(|f| f.parent() == Some(a.as_path())),
        "single-run figures go into the run dir"
    );
    for name in [
        "tracking_leader.png",
        "tracking_follower.png",
        "path3d.png",
        "wrench.png",
        "object.png",
        "rotors.png",
        "joints.png",
    ] {
        assert!(a.join(name).exists(), "{name}");
    }

    let cmp = root.join("cmp");
    let figs = plot_runs(&[a.clone(), b.clone()], &cmp).unwrap();
    assert_pngs(&figs, 5);
    assert!(figs.iter().all(|f| f.parent() == Some(cmp.as_path())));
}

#[test]
fn plot_reports_a_missing_column_in_one_line() {
    let d = tmp("missing");
    synthetic_run(&d, 50, "study1", "model", 1.0);
    let text = std::fs::read_to_string(d.join("trajectory.csv")).unwrap();
    // Rename one column so it is missing.
    std::fs::write(
        d.join("trajectory.csv"),
        text.replacen("internal_force", "other", 1),
    )
    .unwrap();
    let e = plot_runs(&[d.to_path_buf()], &d).unwrap_err().to_string();
    assert!(e.contains("no column `internal_force`"), "{e}");
    assert!(!e.contains('\n'), "{e}");
    let e = plot_runs(&[d.join("nonexistent")], &d)
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("cannot read") && !e.contains('\n'), "{e}");
}

/// Wall-clock start the synthetic logs are stamped with (2025-12-08, epoch ns).
pub(crate) const START_NS: u64 = 1_765_152_000_000_000_000;

/// Messages a topic gets from `rows` rows 1 ms apart: every stride-th row and the last one;
/// the fixed geometry with the first scene message and then once in `FIXED_EVERY`.
fn expected_count(topic: &str, rows: usize) -> usize {
    let [data, scene] = uam::mcap_log::strides(1e-3);
    let count = |s: usize| rows.div_ceil(s) + usize::from(!(rows - 1).is_multiple_of(s));
    match topic {
        "/tf" | "/scene" => count(scene),
        "/scene/fixed" => count(scene).div_ceil(uam::viz::FIXED_EVERY as usize),
        _ => count(data),
    }
}

#[test]
fn mcap_reads_back_with_expected_channels_and_counts() {
    let d = tmp("mcap");
    let rows = 1234;
    synthetic_run(&d, rows, "study1", "model", 1.0);
    let p = uam_model::params::Params::paper();
    let path = write_mcap(&d, &p, START_NS).unwrap();
    assert_eq!(path, d.join("run.mcap"));

    let buf = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&buf).unwrap().expect("summary section");
    let mut topics: Vec<String> = summary.channels.values().map(|c| c.topic.clone()).collect();
    topics.sort();
    let mut expected: Vec<String> = CHANNELS.iter().map(|s| s.to_string()).collect();
    expected.sort();
    assert_eq!(topics, expected);
    for c in summary.channels.values() {
        // Protobuf with its descriptor set as the schema: Foxglove decodes it without plugins.
        assert_eq!(c.message_encoding, "protobuf", "{}", c.topic);
        let schema = c.schema.as_ref().expect("every channel has a schema");
        assert_eq!(schema.encoding, "protobuf");
        let want = match c.topic.as_str() {
            "/tf" => "foxglove.FrameTransforms",
            "/scene" | "/scene/fixed" => "foxglove.SceneUpdate",
            "/object" => "object.Object",
            t if t.ends_with("/state") => "uamstate.UamState",
            _ => "uamcommand.UamCommand",
        };
        assert_eq!(schema.name, want);
    }
    let total: usize = CHANNELS.iter().map(|t| expected_count(t, rows)).sum();
    assert_eq!(summary.stats.as_ref().unwrap().message_count, total as u64);

    let mut per_topic = std::collections::BTreeMap::<String, usize>::new();
    let mut last_time = std::collections::BTreeMap::<String, u64>::new();
    let end_ns = START_NS + ((rows - 1) as f64 * 1e-3 * 1e9).round() as u64;
    for m in mcap::MessageStream::new(&buf).unwrap() {
        let m = m.unwrap();
        assert!(
            (START_NS..=end_ns).contains(&m.log_time),
            "log time {} is the wall-clock start + sim time",
            m.log_time
        );
        if m.channel.topic == "/tf" {
            let tf = <foxglove::messages::FrameTransforms as prost::Message>::decode(&m.data[..])
                .unwrap();
            assert_eq!(tf.transforms.len(), uam::viz::scene::all_frames(2).len());
            let ts = tf.transforms[0].timestamp.unwrap();
            assert_eq!(
                m.log_time,
                ts.total_nanos(),
                "transform stamps are the log time"
            );
        } else if !m.channel.topic.starts_with("/scene") {
            // Field 1 of every typed message is `t` (a double: tag 0x09, 8 bytes LE).
            assert_eq!(m.data[0], 0x09, "{}", m.channel.topic);
            let t = f64::from_le_bytes(m.data[1..9].try_into().unwrap());
            assert_eq!(m.log_time, START_NS + (t * 1e9).round() as u64);
        }
        let last = last_time.entry(m.channel.topic.clone()).or_insert(0);
        assert!(m.log_time >= *last);
        *last = m.log_time;
        *per_topic.entry(m.channel.topic.clone()).or_insert(0) += 1;
    }
    assert_eq!(per_topic.len(), CHANNELS.len());
    for (t, n) in &per_topic {
        assert_eq!(*n, expected_count(t, rows), "{t}");
    }
    assert_eq!(uam::mcap_log::count_messages(&path).unwrap(), per_topic);
}

#[test]
fn a_diverged_run_with_a_nan_tail_still_plots_and_logs() {
    let d = tmp("nan");
    synthetic_run(&d, 500, "study3", "model", 0.0);
    let path = d.join("trajectory.csv");
    let mut text = std::fs::read_to_string(&path).unwrap();
    let cols = text.lines().next().unwrap().split(',').count();
    // A last row at t = 0.5 s whose state blew up to NaN/inf.
    let mut row = vec!["0.5".to_string()];
    row.extend((1..cols).map(|i| if i % 2 == 0 { "NaN" } else { "inf" }.to_string()));
    text.push_str(&row.join(","));
    text.push('\n');
    std::fs::write(&path, text).unwrap();
    let figs = plot_runs(&[d.to_path_buf()], &d).unwrap();
    assert_pngs(&figs, 7);
    let other = tmp("nan-other");
    synthetic_run(&other, 500, "study3", "model", 1.0);
    assert_pngs(
        &plot_runs(&[d.to_path_buf(), other.to_path_buf()], &d.join("cmp")).unwrap(),
        5,
    );
    let p = uam_model::params::Params::paper();
    let counts = uam::mcap_log::count_messages(&write_mcap(&d, &p, START_NS).unwrap()).unwrap();
    assert!(
        counts.iter().all(|(t, &n)| n == expected_count(t, 501)),
        "{counts:?}"
    );
}

/// The same checks on a real (short) `uam sim` run, which plots and logs at its end.
#[test]
fn a_real_uam_sim_run_leaves_figures_and_a_readable_mcap() {
    let d = tmp("real");
    let status = std::process::Command::new(crate::support::uam_exe())
        .args(["sim", "--scenario", "step", "--duration", "0.5", "--out"])
        .arg(&*d)
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(status.success(), "uam sim failed: {status}");
    let figs: Vec<PathBuf> = std::fs::read_dir(&*d)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    assert_pngs(&figs, 7);
    let rows = std::fs::read_to_string(d.join("trajectory.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    assert!(rows >= 400, "{rows} rows for 0.5 s");
    let counts = uam::mcap_log::count_messages(&d.join("run.mcap")).unwrap();
    let topics: Vec<&str> = counts.keys().map(String::as_str).collect();
    let mut expected = CHANNELS.to_vec();
    expected.sort();
    assert_eq!(topics, expected);
    assert!(
        counts.iter().all(|(t, &n)| n == expected_count(t, rows)),
        "{counts:?} vs {rows} rows"
    );
}

#[test]
fn the_3d_scene_is_drawn_from_the_scene_messages() {
    let d = tmp("scene");
    synthetic_run(&d, 600, "study1", "model", 1.0);
    let p = uam_model::params::Params::paper();
    let png = d.join("scene.png");
    uam::figures::scene_png(&d, &p, 0.45, &png).unwrap();
    assert_pngs(&[png], 1);
    let e = uam::figures::scene_png(&d.join("nonexistent"), &p, 0.0, &d.join("x.png"))
        .unwrap_err()
        .to_string();
    assert!(!e.contains('\n'), "{e}");
}
