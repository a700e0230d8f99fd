//! Bad configuration, bad command lines and mismatched binaries, against the real
//! `uam` binary and the real process binaries: every case exits non-zero with one `error:`
//! line that names the problem, and never with a panic or a backtrace (RUST_BACKTRACE=1 is set
//! for every child, so a panic would show one). Each test has its own `--instance` and `--out`.

use crate::support;
use support::uam_exe;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

// A workspace member of its own (tests/impostor), so `cargo install --path .` never ships it;
// `uam_exe` builds it next to `uam`.
fn impostor() -> std::path::PathBuf {
    Path::new(uam_exe()).with_file_name("uam-impostor")
}

fn out_dir(name: &str) -> support::Scratch {
    support::out_dir(&format!("bad-{name}"))
}

fn instance(name: &str) -> String {
    format!("b{}_{name}", std::process::id())
}

fn uam(args: &[&str]) -> Output {
    Command::new(uam_exe())
        .args(args)
        .env("RUST_BACKTRACE", "1")
        .stdin(Stdio::null())
        .output()
        .expect("uam runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

/// Non-zero exit, no panic, and stderr is exactly one line: `error: ...` containing every
/// one of `names`. Returns that line.
fn one_line_error(o: &Output, names: &[&str]) -> String {
    let err = stderr(o);
    assert!(
        !o.status.success(),
        "exit {} on bad input:\n{err}",
        o.status
    );
    assert!(
        !err.contains("panicked") && !err.contains("stack backtrace"),
        "panic on bad input:\n{err}"
    );
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "more than one line on stderr:\n{err}");
    assert!(lines[0].starts_with("error: "), "{err}");
    for n in names {
        assert!(lines[0].contains(n), "error does not name `{n}`: {err}");
    }
    lines[0].to_string()
}

/// As [`one_line_error`], for errors of the command line parser (clap): exactly one `error:`
/// line naming the problem, followed only by clap's usage hint.
fn cli_error(o: &Output, names: &[&str]) {
    let err = stderr(o);
    assert!(
        !o.status.success(),
        "exit {} on bad input:\n{err}",
        o.status
    );
    assert!(
        !err.contains("panicked") && !err.contains("stack backtrace"),
        "panic on bad input:\n{err}"
    );
    let errors: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(errors.len(), 1, "not exactly one error line:\n{err}");
    for n in names {
        assert!(errors[0].contains(n), "error does not name `{n}`: {err}");
    }
    for l in err.lines().filter(|l| !l.starts_with("error:")) {
        assert!(
            l.trim().is_empty() || l.starts_with("Usage:") || l.starts_with("For more information"),
            "unexpected stderr line {l:?}:\n{err}"
        );
    }
}

fn shm_left(inst: &str) -> Vec<String> {
    support::shm_files(&format!("uam_{inst}_"))
}

/// `uam sim` and `uam run` with the TOML `config`: both must fail with one line naming all of
/// `names`; the run must leave no iceoryx2 resources behind.
fn bad_config(name: &str, config: &str, names: &[&str]) {
    let out = out_dir(name);
    std::fs::create_dir_all(&out).unwrap();
    let file = out.join("bad.toml");
    std::fs::write(&file, config).unwrap();
    let file = file.to_str().unwrap();
    let sim_out = out.join("sim");
    let o = uam(&[
        "sim",
        "--no-plot",
        "--config",
        file,
        "--out",
        sim_out.to_str().unwrap(),
    ]);
    one_line_error(&o, names);
    assert!(
        !sim_out.join("trajectory.csv").exists(),
        "sim wrote a trajectory"
    );
    let inst = instance(name);
    let o = uam(&[
        "run",
        "--config",
        file,
        "--instance",
        &inst,
        "--out",
        out.join("run").to_str().unwrap(),
    ]);
    one_line_error(&o, names);
    assert!(shm_left(&inst).is_empty(), "{:?}", shm_left(&inst));
}

#[test]
fn unknown_config_key_is_named() {
    bad_config(
        "key",
        "[uav]\nmas = 1.0\n",
        &["uav.mas", "unknown field `mas`"],
    );
}

#[test]
fn bad_sensor_section_is_named() {
    bad_config(
        "sensors",
        "[sensors.pose]\nrate_hz = 5000.0\n",
        &["sensors.pose.rate_hz", "above the control rate"],
    );
    bad_config(
        "sensorkey",
        "[sensors.wrench]\nsigma = 0.1\n",
        &["sensors.wrench", "unknown field `sigma`"],
    );
}

#[test]
fn bad_actuator_section_is_named() {
    bad_config(
        "tau",
        "[actuators]\ntime_constant_up_s = -0.0125\n",
        &["actuators.time_constant_up_s: -0.0125 must be finite and >= 0"],
    );
    bad_config(
        "taunan",
        "[actuators]\ntime_constant_down_s = nan\n",
        &["actuators.time_constant_down_s: NaN must be finite and >= 0"],
    );
    bad_config(
        "minspeed",
        "[actuators]\nmin_rotor_speed = 900.0\n",
        &["actuators.min_rotor_speed: 900 rad/s must be below uav.max_rotor_speed"],
    );
}

#[test]
fn wrong_type_in_config_is_named() {
    bad_config(
        "type",
        "[uav]\nmass = \"heavy\"\n",
        &["uav.mass", "invalid type", "expected f64"],
    );
}

#[test]
fn negative_mass_is_named() {
    bad_config(
        "mass",
        "[object]\nmass = -1.0\n",
        &["object.mass: -1 must be positive"],
    );
    bad_config(
        "linkmass",
        "[arm]\ntool = [0.2, 0.0, 0.0]\nq_ref_deg = [90.0]\n\
         [[arm.links]]\njoint_offset = [0.0, 0.0, -0.1]\njoint_axis = [0.0, 1.0, 0.0]\n\
         mass = -0.2\ncom = [0.1, 0.0, 0.0]\ninertia = [1e-4, 1e-3, 1e-3]\n\
         [control]\narm_kp = [1.0]\narm_kd = [0.1]\n\
         [baseline]\njoint_kp = [1.0]\njoint_kd = [0.1]\n",
        &["arm.links[0].mass: -0.2 must be positive"],
    );
}

#[test]
fn impossible_inertia_is_named() {
    bad_config(
        "inertia",
        "[uav]\ninertia = [0.01, 0.01, 0.03]\n",
        &["uav.inertia", "0.01, 0.01, 0.03", "A + B >= C"],
    );
}

#[test]
fn physics_step_above_the_rk4_limit_is_named() {
    // 5 ms divides the 200 Hz period, but the model's fastest mode allows about 2.3 ms.
    bad_config(
        "rk4",
        "[timing]\ncontrol_hz = 200.0\nphysics_dt = 0.005\n",
        &["timing.physics_dt", "0.005 s", "RK4 stability limit"],
    );
}

#[test]
fn bad_config_files_are_named() {
    let out = out_dir("files");
    std::fs::create_dir_all(&out).unwrap();
    let missing = out.join("missing.toml");
    let o = uam(&["sim", "--no-plot", "--config", missing.to_str().unwrap()]);
    one_line_error(&o, &[missing.to_str().unwrap(), "No such file"]);
    let broken = out.join("broken.toml");
    std::fs::write(&broken, "[uav\nmass = 1\n").unwrap();
    let o = uam(&["sim", "--no-plot", "--config", broken.to_str().unwrap()]);
    one_line_error(&o, &["broken.toml", "TOML parse error", "line 1"]);
    let o = uam(&["sim", "--no-plot", "--preset", "heavy"]);
    one_line_error(&o, &["unknown preset `heavy`"]);
}

#[test]
fn unknown_scenario_is_named() {
    for cmd in ["sim", "run"] {
        let o = uam(&[cmd, "--scenario", "loop", "--out", "/nonexistent/never"]);
        cli_error(&o, &["unknown scenario `loop`", "--scenario"]);
    }
    let o = uam(&["run", "--mode", "fast"]);
    cli_error(&o, &["unknown mode `fast`"]);
}

#[test]
fn bad_numbers_on_the_command_line_are_named() {
    let inst = instance("num");
    let o = uam(&["run", "--instance", &inst, "--duration=-1"]);
    one_line_error(&o, &["--duration", "-1", "positive"]);
    let o = uam(&["run", "--instance", &inst, "--rate", "0"]);
    one_line_error(&o, &["--rate", "positive"]);
    let o = uam(&["run", "--instance", "a/b"]);
    one_line_error(&o, &["--instance", "`a/b`"]);
    let o = uam(&["sim", "--no-plot", "--duration", "NaN"]);
    one_line_error(&o, &["--duration", "NaN"]);
}

#[test]
fn unwritable_output_folder_is_named() {
    // We run as root, so permissions do not stop writes: a path beneath a regular file does.
    let base = out_dir("unwritable");
    std::fs::create_dir_all(&base).unwrap();
    let file = base.join("file.txt");
    std::fs::write(&file, "not a directory\n").unwrap();
    let bad = file.join("sub");
    let bad = bad.to_str().unwrap();
    let o = uam(&["sim", "--no-plot", "--duration", "0.1", "--out", bad]);
    one_line_error(&o, &[bad, "Not a directory"]);
    let inst = instance("unwritable");
    let o = uam(&[
        "run",
        "--duration",
        "0.1",
        "--instance",
        &inst,
        "--out",
        bad,
    ]);
    one_line_error(&o, &["output folder", bad, "Not a directory"]);
    // A folder that exists but whose trajectory cannot be created: the plant fails, the
    // launcher reports it in one line and cleans up.
    let out = base.join("blocked");
    std::fs::create_dir_all(out.join("trajectory.csv")).unwrap();
    let o = uam(&[
        "run",
        "--duration",
        "0.1",
        "--instance",
        &inst,
        "--out",
        out.to_str().unwrap(),
    ]);
    one_line_error(
        &o,
        &["uam-plant failed", "trajectory.csv", "Is a directory"],
    );
    assert!(shm_left(&inst).is_empty(), "{:?}", shm_left(&inst));
    // The failed run's summary is there: --force to write over it.
    let o = uam(&[
        "sim",
        "--no-plot",
        "--force",
        "--out",
        out.to_str().unwrap(),
    ]);
    one_line_error(&o, &["trajectory.csv", "Is a directory"]);
}

// ---------------------------------------------------------------------------------------------
// Mismatched message versions: `uam-impostor` speaks `uam_state_v3` / `uam_command_v2` on the
// same services, with the same iceoryx2 config and prefix as the real processes.

/// A sibling process binary (`uam-leader`, ...) next to `uam`. `cargo build --release
/// --workspace` (as .ci/run does) puts them there; if one is missing, a short `uam run` builds
/// them (the launcher does that itself).
fn sibling(name: &str) -> PathBuf {
    let bin = Path::new(uam_exe()).parent().unwrap().join(name);
    if !bin.is_file() {
        let out = out_dir("build-siblings");
        let inst = instance("build");
        let o = uam(&[
            "run",
            "--duration",
            "0.05",
            "--instance",
            &inst,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "building siblings: {}", stderr(&o));
    }
    assert!(bin.is_file(), "{} missing", bin.display());
    bin
}

struct Impostor(std::process::Child);

impl Impostor {
    /// Starts `uam-impostor` and waits for its `ready` line (it opened the service).
    fn start(inst: &str, args: &[&str]) -> Impostor {
        use std::io::{BufRead, BufReader};
        let mut child = Command::new(impostor())
            .args(["--instance", inst])
            .args(args)
            .env("RUST_BACKTRACE", "1")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("uam-impostor runs");
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        assert!(line.starts_with("ready uam-impostor"), "impostor: {line:?}");
        Impostor(child)
    }
}

impl Drop for Impostor {
    fn drop(&mut self) {
        // SAFETY: kill(2) on the child this test started.
        unsafe { libc::kill(self.0.id() as libc::pid_t, libc::SIGTERM) };
        let _ = self.0.wait();
    }
}

/// Runs `cmd` and waits at most `limit` for it to exit.
fn output_within(mut cmd: Command, limit: Duration) -> (Output, Duration) {
    let t0 = Instant::now();
    let mut child = cmd
        .env("RUST_BACKTRACE", "1")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("process starts");
    while child.try_wait().unwrap().is_none() {
        if t0.elapsed() > limit {
            let _ = child.kill();
            let o = child.wait_with_output().unwrap();
            panic!(
                "still running after {limit:?}; stderr: {}",
                String::from_utf8_lossy(&o.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let took = t0.elapsed();
    (child.wait_with_output().unwrap(), took)
}

#[test]
fn a_newer_state_type_on_the_service_stops_the_real_leader_at_connect() {
    let leader = sibling("uam-leader");
    let inst = instance("vm_leader");
    let out = out_dir("vm_leader");
    std::fs::create_dir_all(&out).unwrap();
    let params = out.join("params.toml");
    std::fs::write(&params, uam_model::params::Params::paper().to_toml()).unwrap();
    // The "newer plant" created uam/<inst>/leader/state with uam_state_v3.
    let imp = Impostor::start(&inst, &["--role", "leader", "--topic", "state"]);
    let mut cmd = Command::new(&leader);
    cmd.args(["--instance", &inst, "--params", params.to_str().unwrap()]);
    let (o, took) = output_within(cmd, Duration::from_secs(10));
    drop(imp);
    let service = format!("uam/{inst}/leader/state");
    let line = one_line_error(
        &o,
        &[&service, "message type mismatch", "uam_state_v2", "rebuild"],
    );
    assert!(took < Duration::from_secs(5), "took {took:?}: {line}");
    // The impostor's own node is gone; release what the instance left (its node counter).
    let _ = uam_node::release_instance(&inst);
}

#[test]
fn a_newer_binary_cannot_join_a_running_plant() {
    let _rt = support::realtime_alone();
    let inst = instance("vm_plant");
    let out = out_dir("vm_plant");
    let run = Command::new(uam_exe())
        .args(["run", "--mode", "realtime", "--duration", "3", "--no-rt"])
        .args(["--instance", &inst, "--out", out.to_str().unwrap()])
        .env("RUST_BACKTRACE", "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("uam runs");
    // Wait until the plant is up: its ports exist once it prints `ready`.
    let log = out.join("logs").join("uam-plant.log");
    let t0 = Instant::now();
    while !std::fs::read_to_string(&log)
        .map(|t| t.lines().any(|l| l.starts_with("ready uam-plant ")))
        .unwrap_or(false)
    {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "plant never became ready"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    // A "newer" controller subscribing to the plant's state, and one publishing commands.
    for (role, topic, side) in [
        ("leader", "state", "subscriber"),
        ("follower", "command", "publisher"),
    ] {
        let mut cmd = Command::new(impostor());
        cmd.args(["--instance", &inst, "--role", role, "--topic", topic])
            .args(["--side", side, "--hold", "0"]);
        let (o, took) = output_within(cmd, Duration::from_secs(10));
        // Today's types and the impostor's newer ones.
        let (ours, newer) = match topic {
            "state" => ("uam_state_v2", "uam_state_v3"),
            _ => ("uam_command_v1", "uam_command_v2"),
        };
        let service = format!("uam/{inst}/{role}/{topic}");
        let line = one_line_error(&o, &[&service, "message type mismatch"]);
        assert!(
            !line.contains(ours),
            "the impostor names its own newer type, not today's {ours}: {line}"
        );
        assert!(line.contains(newer), "{line}");
        assert!(took < Duration::from_secs(5), "took {took:?}: {line}");
    }
    // The real run is not disturbed.
    let o = run.wait_with_output().unwrap();
    assert!(o.status.success(), "run failed: {}", stderr(&o));
    let text = std::fs::read_to_string(out.join("summary.json")).unwrap();
    let s: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(s["periods"], 3000, "{s}");
}

#[test]
fn a_controller_that_never_answers_stops_a_realtime_plant_before_its_clock_starts() {
    let _rt = support::realtime_alone();
    let inst = instance("silent");
    let out = out_dir("silent");
    std::fs::create_dir_all(&out).unwrap();
    let params = out.join("params.toml");
    std::fs::write(&params, uam_model::params::Params::paper().to_toml()).unwrap();
    // The follower's two ports, connected with today's types, answering nothing.
    let silent = [("state", "subscriber"), ("command", "publisher")].map(|(topic, side)| {
        let args = [
            "--today", "--role", "follower", "--topic", topic, "--side", side,
        ];
        Impostor::start(&inst, &[&args[..], &["--hold", "30"]].concat())
    });
    let leader = Command::new(sibling("uam-leader"))
        .args(["--instance", &inst, "--params", params.to_str().unwrap()])
        .args(["--mode", "realtime", "--no-rt"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("uam-leader runs");
    let mut plant = Command::new(sibling("uam-plant"));
    plant
        .args(["--instance", &inst, "--params", params.to_str().unwrap()])
        .args(["--mode", "realtime", "--no-rt", "--peer-timeout-ms", "500"])
        .arg("--out")
        .arg(&*out);
    let (o, took) = output_within(plant, Duration::from_secs(20));
    drop(Impostor(leader));
    drop(silent);
    one_line_error(
        &o,
        &["follower did not answer the first state within 0.5 s"],
    );
    assert!(took < Duration::from_secs(10), "took {took:?}");
    // The clock never started: not one period was flown.
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap_or_default();
    assert!(csv.lines().count() <= 1, "rows were flown:\n{csv}");
    let _ = uam_node::release_instance(&inst);
}
