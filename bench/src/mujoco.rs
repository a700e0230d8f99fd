//! The yardstick of the in-process loop: the same pair built natively in MuJoCo (two soft
//! welds for the grasps, 1 ms implicitfast, rolled out in C; `bench/mujoco/pair.py`), timed in
//! the same run so the ratio holds on a loaded machine. Needs `python3` with the `mujoco`
//! package (`pip install mujoco`); without it the line says so and the rest goes on.

use std::path::Path;
use std::process::Command;

const SCRIPT: &str = include_str!("../mujoco/pair.py");

/// Simulated seconds per wall second of MuJoCo's rollout of `seconds` (best of `repeat`), or
/// why there is none.
pub fn sim_rate(scratch: &Path, seconds: f64, repeat: usize) -> Result<f64, String> {
    let script = scratch.join("mujoco_pair.py");
    std::fs::write(&script, SCRIPT).map_err(|e| format!("{}: {e}", script.display()))?;
    let out = Command::new("python3")
        .arg(&script)
        .arg(seconds.to_string())
        .arg(repeat.max(1).to_string())
        .output()
        .map_err(|e| format!("python3: {e}"))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let last = err.lines().last().unwrap_or("").trim().to_string();
        return Err(format!("{last} (pip install mujoco)"));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    // "mujoco <version> <steps> steps best <s> s: <x> sim-s/s"
    text.split_whitespace()
        .rev()
        .nth(1)
        .and_then(|x| x.parse().ok())
        .ok_or_else(|| format!("unexpected output: {}", text.trim()))
}
