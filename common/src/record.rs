//! What a run records: one trajectory row per control period (CSV), the running metrics, and
//! the summary. Shared by `uam sim` and the `uam-plant` process, so both write the same bytes.

use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;
use std::io::Write;

use crate::msg::MAX_JOINTS;
use crate::plant::{Plant, PortStats};
use crate::scenario::Scenario;

/// Most columns a row can have (n = MAX_JOINTS).
pub const MAX_COLUMNS: usize = 1 + 2 * (37 + 2 * MAX_JOINTS) + 6;

/// Column names for an arm of `n` joints.
pub fn columns(n: usize) -> Vec<String> {
    let mut c = vec!["t".to_string()];
    for p in ["l_", "f_"] {
        for s in [
            "x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "vz", "wx", "wy", "wz",
        ] {
            c.push(format!("{p}{s}"));
        }
        for k in 1..=n {
            c.push(format!("{p}q{k}"));
        }
        for k in 1..=n {
            c.push(format!("{p}qd{k}"));
        }
        for s in [
            "xr", "yr", "zr", "yawr", "fx", "fy", "fz", "tx", "ty", "tz", "rotor1", "rotor2",
            "rotor3", "rotor4", "sat", "failsafe",
        ] {
            c.push(format!("{p}{s}"));
        }
    }
    for s in [
        "beam_x",
        "beam_y",
        "beam_z",
        "internal_force",
        "force_sum_z",
        "force_sum_expected_z",
    ] {
        c.push(s.to_string());
    }
    c
}

/// One trajectory row, fixed size (no allocation per tick).
#[derive(Debug, Clone, Copy)]
pub struct Row {
    pub len: usize,
    pub values: [f64; MAX_COLUMNS],
}

impl Row {
    /// The row of the plant's current tick (call after `sense` and `apply`, before `advance`).
    pub fn from_plant(plant: &mut Plant) -> Row {
        let n = plant.n_joints();
        let mut r = Row {
            len: 0,
            values: [0.0; MAX_COLUMNS],
        };
        let mut push = |v: f64| {
            r.values[r.len] = v;
            r.len += 1;
        };
        push(plant.time_s());
        for i in 0..2 {
            let role = if i == 0 {
                crate::msg::Role::Leader
            } else {
                crate::msg::Role::Follower
            };
            let s = plant.state(role);
            for v in s.position {
                push(v);
            }
            let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                s.quaternion[0],
                s.quaternion[1],
                s.quaternion[2],
                s.quaternion[3],
            ));
            let (roll, pitch, yaw) = q.euler_angles();
            for v in [roll, pitch, yaw] {
                push(v);
            }
            for v in s.velocity.iter().chain(&s.omega) {
                push(*v);
            }
            for k in 0..n {
                push(s.q[k]);
            }
            for k in 0..n {
                push(s.qd[k]);
            }
            let c = &plant.last_command[i];
            for v in c.ref_position {
                push(v);
            }
            push(c.ref_yaw);
            for v in s.wrench {
                push(v);
            }
            for v in plant.mixed[i].rotor_speed {
                push(v);
            }
            push(if plant.mixed[i].saturated() { 1.0 } else { 0.0 });
            push(if plant.failsafe[i] { 1.0 } else { 0.0 });
        }
        let b = plant.beam_position();
        let fi = plant.internal_force();
        let fs = plant.data.wrench[0][2] + plant.data.wrench[1][2];
        let fe = plant.force_sum_expected_z();
        for v in [b.x, b.y, b.z, fi, fs, fe] {
            push(v);
        }
        r
    }

    pub fn as_slice(&self) -> &[f64] {
        &self.values[..self.len]
    }

    /// Writes the row as one CSV line (shortest round-trip formatting: deterministic).
    pub fn write_csv(&self, w: &mut impl Write) -> std::io::Result<()> {
        for (k, v) in self.as_slice().iter().enumerate() {
            if k > 0 {
                w.write_all(b",")?;
            }
            write!(w, "{v}")?;
        }
        w.write_all(b"\n")
    }
}

pub fn write_header(w: &mut impl Write, n: usize) -> std::io::Result<()> {
    writeln!(w, "{}", columns(n).join(","))
}

/// Per-UAM figures of a run.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct UamSummary {
    pub rms_position_error_m: f64,
    pub max_position_error_m: f64,
    pub saturation_fraction: f64,
    pub failsafe_entries: u64,
    pub failsafe_periods: u64,
    pub commands_accepted: u64,
    pub commands_rejected: u64,
    pub commands_missing: u64,
    pub max_tilt_rad: f64,
}

/// Settling of one leader step: time from the step until the error stays within the band.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Settling {
    pub step_time_s: f64,
    /// None if the leader never settled before the next step.
    pub settling_time_s: Option<f64>,
}

pub const SETTLING_BAND_M: f64 = 0.05;

#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub scenario: String,
    pub controller: String,
    pub object: String,
    pub beta: f64,
    pub mode: String,
    pub duration_s: f64,
    pub periods: u64,
    /// The physics sub-step used (chosen by the plant when `physics_dt = "auto"`), s.
    pub physics_dt_s: f64,
    pub diverged: bool,
    pub diverged_at_s: Option<f64>,
    /// Fraction of control periods in which either UAM's mixer limited its command.
    pub saturation_fraction: f64,
    pub leader: UamSummary,
    pub follower: UamSummary,
    /// Follower position relative to the leader, against the start offset turned by the
    /// leader's yaw.
    pub formation_rms_m: f64,
    pub formation_max_m: f64,
    pub internal_force_rms_n: f64,
    pub internal_force_max_n: f64,
    /// max |F_z^l + F_z^f - expected| (see `Plant::force_sum_expected_z`), after the first
    /// period.
    pub force_sum_error_max_n: f64,
    pub leader_settling: Vec<Settling>,
    /// Peak-to-peaks over the last 2 s of each hold segment (see [`crate::residual`]).
    pub residual_oscillation: Vec<crate::residual::HoldOscillation>,
    pub wall_s: f64,
    pub realtime_factor: f64,
}

/// Running metrics, updated once per tick without allocation.
#[derive(Debug, Clone)]
pub struct Metrics {
    scenario: Scenario,
    offset0: Vector3<f64>,
    periods: u64,
    sat_any: u64,
    err2: [f64; 2],
    err_max: [f64; 2],
    tilt_max: [f64; 2],
    form2: f64,
    form_max: f64,
    fi2: f64,
    fi_max: f64,
    fsum_max: f64,
    /// Per step: last time the leader was outside the band, and whether it is inside now.
    last_outside: [f64; 8],
    residual: crate::residual::Residual,
}

impl Metrics {
    pub fn new(plant: &Plant, scenario: Scenario) -> Metrics {
        let (pl, ql) = plant.pose(0);
        let (pf, _) = plant.pose(1);
        let yaw0 = ql.euler_angles().2;
        let offset0 = UnitQuaternion::from_euler_angles(0.0, 0.0, -yaw0) * (pf - pl);
        Metrics {
            scenario,
            offset0,
            periods: 0,
            sat_any: 0,
            err2: [0.0; 2],
            err_max: [0.0; 2],
            tilt_max: [0.0; 2],
            form2: 0.0,
            form_max: 0.0,
            fi2: 0.0,
            fi_max: 0.0,
            fsum_max: 0.0,
            last_outside: [0.0; 8],
            residual: crate::residual::Residual::new(&scenario),
        }
    }

    /// Takes this tick's row (see [`columns`] for the layout).
    pub fn update(&mut self, plant: &Plant, row: &Row) {
        let t = plant.time_s();
        let n = plant.n_joints();
        let per = 12 + 2 * n + 16;
        let v = row.as_slice();
        let mut pos = [Vector3::zeros(); 2];
        let mut ch = [[0.0; 13]; 2];
        for i in 0..2 {
            let o = 1 + i * per;
            let r = o + 12 + 2 * n;
            ch[i][..3].copy_from_slice(&v[o..o + 3]);
            ch[i][3..6].copy_from_slice(&v[r..r + 3]);
            ch[i][6..9].copy_from_slice(&v[o + 3..o + 6]);
            ch[i][9..13].copy_from_slice(&v[r + 10..r + 14]);
            let p = Vector3::new(v[o], v[o + 1], v[o + 2]);
            pos[i] = p;
            let r = o + 12 + 2 * n;
            let e = (p - Vector3::new(v[r], v[r + 1], v[r + 2])).norm();
            self.err2[i] += e * e;
            self.err_max[i] = self.err_max[i].max(e);
            let tilt = (v[o + 3].cos() * v[o + 4].cos()).clamp(-1.0, 1.0).acos();
            self.tilt_max[i] = self.tilt_max[i].max(tilt);
            if i == 0 {
                for (k, t0) in self.scenario.kind.step_times().iter().enumerate().take(8) {
                    let next = self
                        .scenario
                        .kind
                        .step_times()
                        .get(k + 1)
                        .copied()
                        .unwrap_or(f64::INFINITY);
                    if t >= *t0 && t < next && e > SETTLING_BAND_M {
                        self.last_outside[k] = t;
                    }
                }
            }
        }
        self.residual.update(t, &ch);
        let sat = plant.mixed[0].saturated() || plant.mixed[1].saturated();
        if sat {
            self.sat_any += 1;
        }
        let yaw_l = v[1 + 5];
        let expected = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_l) * self.offset0;
        let f = (pos[1] - pos[0] - expected).norm();
        self.form2 += f * f;
        self.form_max = self.form_max.max(f);
        let tail = &v[v.len() - 6..];
        let fi = tail[3];
        self.fi2 += fi * fi;
        self.fi_max = self.fi_max.max(fi.abs());
        if self.periods > 1 {
            self.fsum_max = self.fsum_max.max((tail[4] - tail[5]).abs());
        }
        self.periods += 1;
    }

    #[allow(clippy::too_many_arguments)]
    pub fn summary(
        &self,
        plant: &Plant,
        controller: &str,
        beta: f64,
        mode: &str,
        diverged_at: Option<f64>,
        wall_s: f64,
    ) -> Summary {
        let n = self.periods.max(1) as f64;
        let uam = |i: usize, st: &PortStats| UamSummary {
            rms_position_error_m: (self.err2[i] / n).sqrt(),
            max_position_error_m: self.err_max[i],
            saturation_fraction: st.saturated_periods as f64 / n,
            failsafe_entries: st.failsafe_entries,
            failsafe_periods: st.failsafe_periods,
            commands_accepted: st.accepted,
            commands_rejected: st.rejected(),
            commands_missing: st.missing,
            max_tilt_rad: self.tilt_max[i],
        };
        let steps = self.scenario.kind.step_times();
        let t_end = plant.time_s();
        let leader_settling = steps
            .iter()
            .enumerate()
            .take(8)
            .map(|(k, t0)| {
                let next = steps.get(k + 1).copied().unwrap_or(t_end);
                let last = self.last_outside[k];
                // Still outside within the final 0.1 s of the window: not settled.
                let settled = last < next - 0.1 && t_end >= next - 1e-9;
                Settling {
                    step_time_s: *t0,
                    settling_time_s: settled.then(|| (last - t0).max(0.0)),
                }
            })
            .collect();
        let sim_s = plant.time_s();
        Summary {
            scenario: self.scenario.kind.name().to_string(),
            controller: controller.to_string(),
            object: format!("{:?}", plant.model.object).to_lowercase(),
            beta,
            mode: mode.to_string(),
            duration_s: sim_s,
            periods: self.periods,
            physics_dt_s: plant.physics_dt(),
            diverged: diverged_at.is_some(),
            diverged_at_s: diverged_at,
            saturation_fraction: self.sat_any as f64 / n,
            leader: uam(0, &plant.stats[0]),
            follower: uam(1, &plant.stats[1]),
            formation_rms_m: (self.form2 / n).sqrt(),
            formation_max_m: self.form_max,
            internal_force_rms_n: (self.fi2 / n).sqrt(),
            internal_force_max_n: self.fi_max,
            force_sum_error_max_n: self.fsum_max,
            leader_settling,
            residual_oscillation: self.residual.report(),
            wall_s,
            realtime_factor: if wall_s > 0.0 {
                sim_s / wall_s
            } else {
                f64::INFINITY
            },
        }
    }
}

impl Summary {
    /// A short human summary.
    pub fn human(&self) -> String {
        let settle: Vec<String> = self
            .leader_settling
            .iter()
            .map(|s| match s.settling_time_s {
                Some(t) => format!("{:.1}s", t),
                None => "unsettled".into(),
            })
            .collect();
        format!(
            "{} ({} controller, {} object, beta {}, {}): {}\n  leader  rms err {:.3} m, max {:.3} m, settling [{}]\n  follower formation rms {:.3} m, max {:.3} m\n  internal force rms {:.2} N, max {:.2} N; force-sum error max {:.3} N\n  saturation {:.2}% of periods; failsafe entries {}/{}\n  {:.1} s simulated in {:.2} s wall ({:.0}x real time), physics step {:.1} us",
            self.scenario,
            self.controller,
            self.object,
            self.beta,
            self.mode,
            if self.diverged { format!("DIVERGED at {:.3} s", self.diverged_at_s.unwrap_or(f64::NAN)) } else { "completed".into() },
            self.leader.rms_position_error_m,
            self.leader.max_position_error_m,
            settle.join(", "),
            self.formation_rms_m,
            self.formation_max_m,
            self.internal_force_rms_n,
            self.internal_force_max_n,
            self.force_sum_error_max_n,
            self.saturation_fraction * 100.0,
            self.leader.failsafe_entries,
            self.follower.failsafe_entries,
            self.duration_s,
            self.wall_s,
            self.realtime_factor,
            self.physics_dt_s * 1e6
        ) + &self.residual_line()
    }

    /// The last hold's residual oscillation, one line (empty when the scenario has none).
    fn residual_line(&self) -> String {
        let Some(h) = self.residual_oscillation.last() else {
            return String::new();
        };
        let f = |o: &crate::residual::Oscillation| {
            format!(
                "pos {:.2} mm, ref {:.2} mm, att {:.3} deg, rotors {:.2} %",
                o.position_m * 1e3,
                o.reference_m * 1e3,
                o.attitude_deg,
                o.rotor_pct
            )
        };
        format!(
            "\n  residual p2p {:.0}-{:.0} s: leader {}; follower {}",
            h.from_s,
            h.to_s,
            f(&h.leader),
            f(&h.follower)
        )
    }
}
