//! `docs/slurm_sweep.sh` without Slurm: the shard each array task runs, for ranges, steps and
//! lists, and the settings it hands `uam sweep`, with the Slurm variables set by hand and a
//! stand-in `uam` that prints its arguments.

use crate::support::out_dir;

use std::path::Path;
use std::process::{Command, Output};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// The script run as an array task with `env`, from the checkout, with `uam` a stub.
fn task(stub: &Path, env: &[(&str, &str)], args: &[&str]) -> Output {
    Command::new("bash")
        .arg(Path::new(ROOT).join("docs/slurm_sweep.sh"))
        .args(args)
        .current_dir(ROOT)
        .env_clear()
        .env("PATH", "/usr/bin:/bin")
        .env("UAM", stub)
        .envs(env.iter().copied())
        .output()
        .expect("bash runs")
}

/// What the stub `uam` was called with.
fn argv(o: &Output) -> String {
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{}\n{out}",
        String::from_utf8_lossy(&o.stderr)
    );
    out.lines()
        .find_map(|l| l.strip_prefix("uam "))
        .unwrap_or_else(|| panic!("uam not called:\n{out}"))
        .to_string()
}

fn shard_of(o: &Output) -> String {
    let a = argv(o);
    let s = a.split_once("--shard ").expect("--shard").1;
    s.split(' ').next().unwrap().to_string()
}

/// The array variables Slurm sets for task `id` of `--array=min-max:step`.
fn array(id: u64, min: u64, max: u64, step: u64, count: u64) -> [(&'static str, String); 5] {
    [
        ("SLURM_ARRAY_TASK_ID", id.to_string()),
        ("SLURM_ARRAY_TASK_MIN", min.to_string()),
        ("SLURM_ARRAY_TASK_MAX", max.to_string()),
        ("SLURM_ARRAY_TASK_STEP", step.to_string()),
        ("SLURM_ARRAY_TASK_COUNT", count.to_string()),
    ]
}

fn refused(o: &Output, names: &[&str]) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "not one line:\n{err}");
    for n in names {
        assert!(err.contains(n), "does not name `{n}`: {err}");
    }
}

#[test]
fn slurm_sweep_script_numbers_shards_from_any_range_and_refuses_a_list() {
    let dir = out_dir("slurm-script");
    let stub = dir.join("uam");
    std::fs::write(&stub, "#!/bin/sh\necho uam \"$@\"\n").unwrap();
    std::fs::set_permissions(&stub, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    let run = |env: &[(&str, String)], args: &[&str]| {
        let env: Vec<(&str, &str)> = env.iter().map(|(k, v)| (*k, v.as_str())).collect();
        task(&stub, &env, args)
    };
    // --array=0-3 and --array=1-7:2: tasks in order are shards 1..4 of 4.
    for (ids, step) in [([0, 1, 2, 3], 1), ([1, 3, 5, 7], 2)] {
        for (k, id) in ids.iter().enumerate() {
            let o = run(&array(*id, ids[0], ids[3], step, 4), &[]);
            assert_eq!(shard_of(&o), format!("{}/4", k + 1), "task {id}");
        }
    }
    // The defaults, the CPUs Slurm gave as --jobs, extra arguments passed on.
    let mut env = array(2, 1, 4, 1, 4).to_vec();
    env.push(("SLURM_CPUS_PER_TASK", "8".into()));
    assert_eq!(
        argv(&run(&env, &["--duration", "2"])),
        "sweep --scenario study1 --sensors realistic --uncertainty \
         examples/uncertainty/realistic.toml --runs 10000 --shard 2/4 --jobs 8 --quiet \
         --out sweep/shard_2 --force --duration 2"
    );
    env.extend([
        ("RUNS", "40".into()),
        ("JOBS", "1".into()),
        ("SCENARIO", "hover".into()),
        ("SENSORS", "ideal".into()),
        ("OUT", "/tmp/x".into()),
    ]);
    assert_eq!(
        argv(&run(&env, &[])),
        "sweep --scenario hover --sensors ideal --uncertainty \
         examples/uncertainty/realistic.toml --runs 40 --shard 2/4 --jobs 1 --quiet \
         --out /tmp/x/shard_2 --force"
    );
    // A list (--array=1,3,4) has no numbering of its own; with SHARDS=N the id is the shard.
    refused(
        &run(&array(3, 1, 4, 1, 3), &[]),
        &["--array is a list", "SHARDS"],
    );
    let mut env = array(7, 3, 7, 1, 2).to_vec();
    env.push(("SHARDS", "20".into()));
    assert_eq!(shard_of(&run(&env, &[])), "7/20");
    env[0].1 = "21".into();
    refused(&run(&env, &[]), &["SHARDS=20", "21"]);
    // Not an array: the whole sweep.
    assert_eq!(shard_of(&run(&[], &[])), "1/1");
    refused(&run(&[("RUNS", "4x".into())], &[]), &["RUNS=`4x`"]);
}

#[test]
fn slurm_sweep_script_copies_a_shard_to_a_host_by_scp() {
    let dir = out_dir("slurm-script-scp");
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    for name in ["uam", "scp"] {
        let f = bin.join(name);
        std::fs::write(&f, format!("#!/bin/sh\necho {name} \"$@\"\n")).unwrap();
        std::fs::set_permissions(&f, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    }
    let o = Command::new("bash")
        .arg(Path::new(ROOT).join("docs/slurm_sweep.sh"))
        .current_dir(ROOT)
        .env_clear()
        .env("PATH", format!("{}:/usr/bin:/bin", bin.display()))
        .env("COPY_TO", "login1:/data/sweep")
        .envs(array(2, 1, 4, 1, 4).iter().map(|(k, v)| (*k, v.as_str())))
        .output()
        .expect("bash runs");
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        out.contains("\nscp -rqB sweep/shard_2 login1:/data/sweep/\n"),
        "{out}"
    );
}

#[test]
fn slurm_sweep_script_without_uam_says_how_to_name_it() {
    let o = Command::new("bash")
        .arg(Path::new(ROOT).join("docs/slurm_sweep.sh"))
        .current_dir(ROOT)
        .env_clear()
        .env("PATH", "/usr/bin:/bin")
        .output()
        .expect("bash runs");
    refused(&o, &["`uam` not found", "UAM=/path/to/uam"]);
}
