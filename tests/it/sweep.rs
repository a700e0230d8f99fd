//! `uam sweep`: shards merged equal the unsharded rows, a merge missing a shard is refused
//! naming it, a row replays alone, a bad sweep is a one-line error naming the field.

use crate::support;

use std::path::Path;
use std::process::Output;

use support::{check, json, out_dir, uam};

const UNCERTAINTY: &str = "seed = 4\n[vary]\nuav.mass = { uniform = [0.9, 1.1] }\nobject.grasp_stiffness_linear = { scale = [0.2, 5.0] }\narm.links.mass = { scale = [0.8, 1.2] }\nsensors.seed = \"per_run\"\n";

fn sweep(file: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "sweep",
        "--quiet",
        "--uncertainty",
        file.to_str().unwrap(),
        "--duration",
        "1",
        "--sensors",
        "realistic",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    uam(&args)
}

#[test]
fn shards_merged_equal_the_unsharded_rows_and_a_row_replays() {
    let dir = out_dir("sweep");
    let file = dir.join("u.toml");
    std::fs::write(&file, UNCERTAINTY).unwrap();
    let all = dir.join("all");
    check(
        &sweep(&file, &all, &["--runs", "7", "--jobs", "2"]),
        "sweep",
    );
    let s1 = dir.join("s1");
    let s2 = dir.join("s2");
    check(
        &sweep(&file, &s1, &["--runs", "7", "--shard", "1/2"]),
        "shard 1",
    );
    check(
        &sweep(
            &file,
            &s2,
            &["--runs", "7", "--shard", "2/2", "--jobs", "1"],
        ),
        "shard 2",
    );
    let merged = dir.join("merged");
    check(
        &uam(&[
            "sweep",
            "merge",
            s2.to_str().unwrap(),
            s1.to_str().unwrap(),
            "--out",
            merged.to_str().unwrap(),
        ]),
        "merge",
    );
    let a = std::fs::read_to_string(all.join("sweep.csv")).unwrap();
    let m = std::fs::read_to_string(merged.join("sweep.csv")).unwrap();
    assert_eq!(a.lines().count(), 8, "{a}");
    assert_eq!(a, m, "merged shards differ from the unsharded sweep");
    let shard1 = std::fs::read_to_string(s1.join("sweep.csv")).unwrap();
    assert_eq!(
        shard1.lines().count(),
        5,
        "shard 1/2 of 7 runs has runs 0, 2, 4, 6"
    );
    let report = json(&all.join("sweep.json"));
    assert_eq!(report["runs"], 7);
    assert_eq!(report["shard"], serde_json::Value::Null);
    assert_eq!(json(&s1.join("sweep.json"))["shard"], "1/2");
    assert_eq!(json(&merged.join("sweep.json"))["partial"], false);
    let (lo, hi) = (
        report["wilson_95"][0].as_f64().unwrap(),
        report["wilson_95"][1].as_f64().unwrap(),
    );
    let rate = report["success_rate"].as_f64().unwrap();
    assert!(lo <= rate && rate <= hi, "{report}");
    // Row 3 alone: the same outcome as in the table.
    let replay = dir.join("replay");
    let row = format!("{}:3", all.join("sweep.csv").display());
    check(
        &uam(&[
            "sim",
            "--no-plot",
            "--sweep-row",
            &row,
            "--out",
            replay.to_str().unwrap(),
        ]),
        "replay",
    );
    let s = json(&replay.join("summary.json"));
    let line = a.lines().nth(4).unwrap();
    let header: Vec<&str> = a.lines().next().unwrap().split(',').collect();
    let cells: Vec<&str> = line.split(',').collect();
    let col = |n: &str| cells[header.iter().position(|h| *h == n).unwrap()];
    assert_eq!(col("run"), "3");
    // serde_json's default float parser may be off by one ulp; the run itself is exact.
    for c in ["formation_rms_m", "leader_rms_m", "internal_force_max_n"] {
        let key = match c {
            "leader_rms_m" => "rms_position_error_m",
            k => k,
        };
        let v = if c == "leader_rms_m" {
            &s["leader"][key]
        } else {
            &s[key]
        };
        let (a, b) = (col(c).parse::<f64>().unwrap(), v.as_f64().unwrap());
        assert!(
            (a - b).abs() <= 1e-14 * a.abs().max(1e-3),
            "{c}: row {a}, replay {b}"
        );
    }
    assert_eq!(s["periods"], 1000);
}

#[test]
fn a_sweep_merge_missing_a_shard_is_refused_naming_it_unless_allow_partial() {
    let dir = out_dir("sweep-partial");
    let file = dir.join("u.toml");
    std::fs::write(&file, UNCERTAINTY).unwrap();
    let shards: Vec<_> = (1..=2).map(|k| dir.join(format!("s{k}"))).collect();
    for (k, s) in shards.iter().enumerate() {
        let shard = format!("{}/3", k + 1);
        check(
            &sweep(&file, s, &["--runs", "6", "--shard", &shard]),
            &shard,
        );
    }
    let merged = dir.join("merged");
    let merge = |extra: &[&str]| {
        let mut args = vec!["sweep", "merge"];
        args.extend(shards.iter().map(|s| s.to_str().unwrap()));
        args.extend(["--out", merged.to_str().unwrap()]);
        args.extend_from_slice(extra);
        uam(&args)
    };
    one_line_error(
        &merge(&[]),
        &[
            "2 of 6 runs missing",
            "shard 3/3",
            "runs 2, 5",
            "--allow-partial",
        ],
    );
    assert!(
        !merged.exists(),
        "a refused merge wrote {}",
        merged.display()
    );
    let o = merge(&["--allow-partial"]);
    check(&o, "partial merge");
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.starts_with("partial merge, 2 of 6 runs missing: shard 3/3 (runs 2, 5); "),
        "{out}"
    );
    assert!(out.contains(" of 4 runs succeeded"), "{out}");
    let report = json(&merged.join("sweep.json"));
    assert_eq!(report["partial"], true);
    assert_eq!(report["runs"], 4);
    assert_eq!(report["meta"]["runs"], 6);
    assert_eq!(report["missing"]["shards"], serde_json::json!(["3/3"]));
    assert_eq!(report["missing"]["runs"], serde_json::json!([2, 5]));
    assert!(report["verdict"]
        .as_str()
        .unwrap()
        .starts_with("partial merge"));
}

fn one_line_error(o: &Output, names: &[&str]) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "accepted a bad sweep:\n{err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "not one line:\n{err}");
    assert!(!err.contains("panicked"), "{err}");
    for n in names {
        assert!(lines[0].contains(n), "does not name `{n}`: {err}");
    }
}

#[test]
fn a_bad_sweep_is_a_one_line_error_naming_the_field() {
    let dir = out_dir("sweep-bad");
    let out = dir.join("out");
    for (name, text, names) in [
        (
            "unknown",
            "[vary]\nuav.masss = { uniform = [0.9, 1.1] }\n",
            &["uav.masss", "unknown parameter"][..],
        ),
        (
            "empty",
            "[vary]\nobject.length = { uniform = [1.5, 0.8] }\n",
            &["object.length.uniform", "empty range"][..],
        ),
        (
            "top",
            "runs = 5\n[vary]\nuav.mass = { uniform = [0.9, 1.1] }\n",
            &["unknown key `runs`"][..],
        ),
    ] {
        let f = dir.join(format!("{name}.toml"));
        std::fs::write(&f, text).unwrap();
        one_line_error(&sweep(&f, &out, &["--runs", "3"]), names);
    }
    let f = dir.join("good.toml");
    std::fs::write(&f, UNCERTAINTY).unwrap();
    one_line_error(
        &sweep(&f, &out, &["--runs", "0"]),
        &["--runs", "at least 1"],
    );
    let o = sweep(&f, &out, &["--runs", "3", "--shard", "3/2"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--shard"));
}
