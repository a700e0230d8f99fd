//! A recorded run as a backend: plays the states of a `trajectory.csv` (from `uam sim` or
//! `uam run`) to the controllers, period by period, and records the commands they answer
//! with in `commands.csv`. The controllers cannot tell it from the plant; nothing they send
//! changes what they are shown. Useful to test controller builds against a fixed input, and
//! to rehearse the bridge's contract without hardware.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use nalgebra::UnitQuaternion;
use serde::Serialize;

use uam_model::params::Params;
use uam_msg::{state_flags, CommandV1, Role, StateV2};
use uam_node::PortStats;
use uam_node::{self as ipc, Mode};
use uam_plant::trajectory::{col, columns, Trajectory};

use uam_node::{Backend, SummaryCore, TickOutcome};

/// One period of the recording's outputs: the commands answered to it (absent = none).
#[derive(Debug, Clone, Copy)]
struct Answered {
    t: f64,
    cmds: [Option<CommandV1>; 2],
}

/// Reads the recording (through the trajectory schema, `uam_plant::trajectory`): one
/// `[leader, follower]` state pair per row.
pub fn read_states(path: &Path, n: usize) -> Result<Vec<[StateV2; 2]>> {
    let tr = Trajectory::read(path)?;
    if let Some(missing) = columns(n).iter().find(|c| !tr.has(c)) {
        bail!(
            "{}: no column {missing} (a trajectory of a {n}-joint arm is expected)",
            path.display()
        );
    }
    let t = tr.col(col::T)?;
    let mut out = Vec::with_capacity(tr.len());
    for (row, &t) in t.iter().enumerate() {
        let mut pair = [StateV2::ZERO; 2];
        for (i, role) in Role::ALL.into_iter().enumerate() {
            let p = col::SIDES[i];
            let g = |s: &str| -> Result<f64> { Ok(tr.col(&col::side(p, s))?[row]) };
            let g3 = |s: [&str; 3]| -> Result<[f64; 3]> { Ok([g(s[0])?, g(s[1])?, g(s[2])?]) };
            let s = &mut pair[i];
            s.seq = out.len() as u64 + 1;
            s.sim_time_ns = (t * 1e9).round() as u64;
            s.role = role as u32;
            s.n_joints = n as u32;
            s.position = g3(col::POSITION)?;
            let [roll, pitch, yaw] = g3(col::RPY)?;
            let q = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
            s.quaternion = [q.w, q.i, q.j, q.k];
            s.velocity = g3(col::VELOCITY)?;
            s.omega = g3(col::OMEGA)?;
            for k in 0..n {
                s.q[k] = tr.col(&col::joint(p, col::JOINT, k + 1))?[row];
                s.qd[k] = tr.col(&col::joint(p, col::JOINT_RATE, k + 1))?[row];
            }
            let (f, tq) = (g3(col::FORCE)?, g3(col::TORQUE)?);
            s.wrench = [f[0], f[1], f[2], tq[0], tq[1], tq[2]];
            if g(col::FAILSAFE)? != 0.0 {
                s.flags |= state_flags::FAILSAFE;
            }
            if let Err(r) = s.validate(role, n, None) {
                bail!(
                    "{}: row {}: the {} state is not a valid message ({r:?})",
                    path.display(),
                    row + 2,
                    role.name()
                );
            }
        }
        out.push(pair);
    }
    if out.is_empty() {
        bail!("{}: no rows to replay", path.display());
    }
    Ok(out)
}

/// Column names of `commands.csv`.
fn command_columns(n: usize) -> String {
    let mut c = vec![col::T.to_string()];
    for p in col::SIDES {
        for s in [
            "present",
            "seq",
            "state_seq",
            "flags",
            "u1",
            "u2",
            "u3",
            "u4",
        ] {
            c.push(format!("{p}{s}"));
        }
        for k in 1..=n {
            c.push(format!("{p}tau{k}"));
        }
        for s in col::POSITION_REF.iter().chain(&[col::YAW_REF]) {
            c.push(col::side(p, s));
        }
    }
    c.join(",")
}

fn write_answered(w: &mut impl Write, a: &Answered, n: usize) -> std::io::Result<()> {
    write!(w, "{}", a.t)?;
    for c in &a.cmds {
        match c {
            Some(c) => {
                write!(w, ",1,{},{},{}", c.seq, c.state_seq, c.flags)?;
                for v in c.u.iter().chain(&c.tau[..n]).chain(&c.ref_position) {
                    write!(w, ",{v}")?;
                }
                write!(w, ",{}", c.ref_yaw)?;
            }
            None => {
                w.write_all(b",0,0,0,0")?;
                for _ in 0..(4 + n + 4) {
                    w.write_all(b",")?;
                }
            }
        }
    }
    w.write_all(b"\n")
}

fn spawn_recorder(
    path: PathBuf,
    n: usize,
    rx: Receiver<Answered>,
) -> JoinHandle<Result<u64, String>> {
    std::thread::spawn(move || {
        let io = |e: std::io::Error| format!("{}: {e}", path.display());
        let mut w = BufWriter::new(File::create(&path).map_err(io)?);
        writeln!(w, "{}", command_columns(n)).map_err(io)?;
        let mut rows = 0u64;
        for a in rx {
            write_answered(&mut w, &a, n).map_err(io)?;
            rows += 1;
        }
        w.flush().map_err(io)?;
        Ok(rows)
    })
}

#[derive(Debug, Serialize)]
struct ReplaySummary {
    backend: &'static str,
    source: String,
    mode: &'static str,
    periods: u64,
    recorded_periods: u64,
    /// duration_s, wall_s, diverged: the fields the launcher reads.
    #[serde(flatten)]
    core: SummaryCore,
    commands_recorded: u64,
    rows_dropped: u64,
    leader: PortStatsOut,
    follower: PortStatsOut,
    failed: Option<String>,
}

#[derive(Debug, Serialize)]
struct PortStatsOut {
    accepted: u64,
    missing: u64,
    rejected: u64,
    failsafe_entries: u64,
}

impl From<&PortStats> for PortStatsOut {
    fn from(s: &PortStats) -> Self {
        PortStatsOut {
            accepted: s.accepted,
            missing: s.missing,
            rejected: s.rejected.total(),
            failsafe_entries: s.failsafe_entries,
        }
    }
}

pub struct ReplayBackend {
    source: PathBuf,
    states: Vec<[StateV2; 2]>,
    period_ns: u64,
    n: usize,
    mode: Mode,
    ticks: u64,
    k: usize,
    stale_periods: u64,
    missing_run: [u64; 2],
    failsafe: [bool; 2],
    stats: [PortStats; 2],
    tx: Option<SyncSender<Answered>>,
    recorder: Option<JoinHandle<Result<u64, String>>>,
    sent: u64,
    dropped: u64,
    started: Option<Instant>,
    wall_s: f64,
}

impl ReplayBackend {
    /// Loads `source` (a trajectory.csv recorded with the same arm and control rate as `p`);
    /// plays at most `duration_s` of it; records the answers to `out/commands.csv`.
    pub fn new(
        p: &Params,
        source: &Path,
        duration_s: Option<f64>,
        mode: Mode,
        out: &Path,
    ) -> Result<ReplayBackend> {
        let n = p.n_joints();
        let states = read_states(source, n)?;
        let period_ns = p.control_period_ns();
        if states.len() >= 2 {
            let dt = states[1][0].sim_time_ns.abs_diff(states[0][0].sim_time_ns);
            if dt.abs_diff(period_ns) > period_ns / 100 {
                bail!(
                    "{}: recorded at a {:.3} ms period, the parameters say {:.3} ms (set --rate to match)",
                    source.display(),
                    dt as f64 * 1e-6,
                    period_ns as f64 * 1e-6
                );
            }
        }
        let recorded = states.len() as u64;
        let ticks = match duration_s {
            Some(d) => ((d * 1e9 / period_ns as f64).round() as u64).min(recorded),
            None => recorded,
        };
        std::fs::create_dir_all(out).with_context(|| format!("{}", out.display()))?;
        let (tx, rx) = sync_channel::<Answered>(8192);
        let recorder = spawn_recorder(out.join("commands.csv"), n, rx);
        Ok(ReplayBackend {
            source: source.to_path_buf(),
            states,
            period_ns,
            n,
            mode,
            ticks,
            k: 0,
            stale_periods: p.timing.stale_periods as u64,
            missing_run: [0; 2],
            failsafe: [false; 2],
            stats: [PortStats::default(); 2],
            tx: Some(tx),
            recorder: Some(recorder),
            sent: 0,
            dropped: 0,
            started: None,
            wall_s: 0.0,
        })
    }

    fn record(&mut self, a: Answered) -> Result<()> {
        let Some(tx) = &self.tx else {
            bail!("command recorder stopped")
        };
        let mut a = a;
        let until = Instant::now() + Duration::from_secs(10);
        loop {
            match tx.try_send(a) {
                Ok(()) => break,
                Err(TrySendError::Disconnected(_)) => {
                    self.tx = None;
                    return Err(match self.recorder.take().map(JoinHandle::join) {
                        Some(Ok(Err(e))) => anyhow!(e),
                        _ => anyhow!("command recorder stopped"),
                    });
                }
                // Realtime never blocks: drop and count. Lockstep waits, bounded.
                Err(TrySendError::Full(_)) if self.mode == Mode::Realtime => {
                    self.dropped += 1;
                    return Ok(());
                }
                Err(TrySendError::Full(back)) if Instant::now() < until => {
                    a = back;
                    std::thread::sleep(Duration::from_micros(200));
                }
                Err(TrySendError::Full(_)) => bail!("command recorder stalled for 10 s"),
            }
        }
        self.sent += 1;
        Ok(())
    }
}

impl Backend for ReplayBackend {
    fn name(&self) -> &'static str {
        "replay"
    }
    fn period_ns(&self) -> u64 {
        self.period_ns
    }
    fn n_joints(&self) -> usize {
        self.n
    }
    fn ticks(&self) -> Option<u64> {
        Some(self.ticks)
    }

    fn begin_tick(&mut self) -> Result<[StateV2; 2]> {
        self.started.get_or_insert_with(Instant::now);
        let mut s = self.states[self.k.min(self.states.len() - 1)];
        for (i, st) in s.iter_mut().enumerate() {
            if self.failsafe[i] {
                st.flags |= state_flags::FAILSAFE;
            }
        }
        Ok(s)
    }

    fn end_tick(&mut self, cmds: [Option<&CommandV1>; 2]) -> Result<TickOutcome> {
        let t = self.states[self.k.min(self.states.len() - 1)][0].sim_time_ns as f64 * 1e-9;
        for (i, c) in cmds.iter().enumerate() {
            let st = &mut self.stats[i];
            if c.is_some() {
                st.accepted += 1;
                self.missing_run[i] = 0;
                self.failsafe[i] = false;
            } else {
                st.missing += 1;
                self.missing_run[i] += 1;
                // The plant's duty, emulated: stale for `stale_periods` → failsafe.
                if !self.failsafe[i] && self.missing_run[i] >= self.stale_periods {
                    self.failsafe[i] = true;
                    st.failsafe_entries += 1;
                }
            }
            if self.failsafe[i] {
                st.failsafe_periods += 1;
            }
        }
        self.record(Answered {
            t,
            cmds: [cmds[0].copied(), cmds[1].copied()],
        })?;
        self.k += 1;
        if let Some(t0) = self.started {
            self.wall_s = t0.elapsed().as_secs_f64();
        }
        Ok(if self.k >= self.states.len() {
            TickOutcome::Ended
        } else {
            TickOutcome::Continue
        })
    }

    fn stats(&mut self) -> &mut [PortStats; 2] {
        &mut self.stats
    }

    fn rows_dropped(&self) -> u64 {
        self.dropped
    }

    fn finish(&mut self, out: &Path, failed: Option<&str>) -> Result<()> {
        self.tx = None;
        let written = match self.recorder.take() {
            Some(h) => h
                .join()
                .map_err(|_| anyhow!("command recorder panicked"))?
                .map_err(anyhow::Error::msg)?,
            None => 0,
        };
        self.dropped += self.sent.saturating_sub(written);
        let s = ReplaySummary {
            backend: "replay",
            source: self.source.display().to_string(),
            mode: self.mode.name(),
            periods: self.k as u64,
            recorded_periods: self.states.len() as u64,
            core: SummaryCore {
                duration_s: self.k as f64 * self.period_ns as f64 * 1e-9,
                wall_s: self.wall_s,
                diverged: false,
            },
            commands_recorded: written,
            rows_dropped: self.dropped,
            leader: (&self.stats[0]).into(),
            follower: (&self.stats[1]).into(),
            failed: failed.map(str::to_string),
        };
        ipc::write_json(&out.join("summary.json"), &s).map_err(anyhow::Error::msg)?;
        let text = format!(
            "replay of {}: {} of {} recorded periods played ({:.2} s) in {:.2} s; commands recorded {} (leader {} accepted, {} missing, {} rejected, {} failsafe entries; follower {} accepted, {} missing, {} rejected, {} failsafe entries) -> {}\n",
            s.source,
            s.periods,
            s.recorded_periods,
            s.core.duration_s,
            s.core.wall_s,
            s.commands_recorded,
            s.leader.accepted,
            s.leader.missing,
            s.leader.rejected,
            s.leader.failsafe_entries,
            s.follower.accepted,
            s.follower.missing,
            s.follower.rejected,
            s.follower.failsafe_entries,
            out.join("commands.csv").display()
        );
        let human = out.join("summary.txt");
        std::fs::write(&human, text).with_context(|| format!("{}", human.display()))?;
        Ok(())
    }
}
