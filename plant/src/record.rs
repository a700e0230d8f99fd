//! What a tick records ([`TickRecord`], returned by `Plant::end_tick`: everything the
//! trajectory row, the metrics and the logs read, so nothing reaches back into the plant), the
//! running metrics, and the run summary. Shared by `uam sim` and the `uam-plant` process, so
//! both write the same bytes.

use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;

use crate::facts::PlantFacts;
use uam_control::scenario::{Scenario, ScenarioKind, STUDY3_YAW_RAD, STUDY3_YAW_START_S};
use uam_msg::{CommandV1, StateV2};
use uam_tick::PortStats;

/// One tick of the plant, taken after the commands were applied and before the integration:
/// the states published this tick, what is applied, the object's numbers.
#[derive(Debug, Clone, Copy)]
pub struct TickRecord {
    /// Simulation time of the tick, s.
    pub t: f64,
    pub n_joints: usize,
    /// Both UAMs' states of this tick (as published, stamps aside).
    pub states: [StateV2; 2],
    /// Roll, pitch, yaw of each state ([`euler`]), taken once per tick for the metrics and the
    /// trajectory row alike.
    pub attitude: [(f64, f64, f64); 2],
    /// The command last applied to each UAM (its references are logged).
    pub commands: [CommandV1; 2],
    /// Rotor speeds the mixer gives for the applied inputs, rad/s.
    pub rotor_speed: [[f64; 4]; 2],
    /// The rotors' actual speeds at the tick's start, rad/s, when they lag their commands
    /// (`None` with ideal actuators: they are `rotor_speed`).
    pub rotor_state: Option<[[f64; 4]; 2]>,
    /// The controllers' estimate against the truth (position m, velocity m/s, attitude rad),
    /// when they fly on an estimate (`None`: the states carry the truth).
    pub estimate_error: Option<[crate::witness::EstimateError; 2]>,
    /// Whether the mixer limited the applied command.
    pub saturated: [bool; 2],
    /// Whether the plant holds the UAM in failsafe.
    pub failsafe: [bool; 2],
    /// Beam centre (rigid) or the grippers' midpoint (spring), world, m.
    pub beam_position: [f64; 3],
    /// Axial force in the beam, tension positive, N.
    pub internal_force: f64,
    /// `F_z^l + F_z^f` and its expected value (see `Plant::force_sum_expected_z`), N.
    pub force_sum_z: f64,
    pub force_sum_expected_z: f64,
}

impl TickRecord {
    /// UAV `i`'s tilt from level, rad, and its distance from its position reference, m.
    pub fn tilt_and_error(&self, i: usize) -> (f64, f64) {
        let (roll, pitch, _) = self.attitude[i];
        let tilt = (roll.cos() * pitch.cos()).clamp(-1.0, 1.0).acos();
        let p = Vector3::from(self.states[i].position);
        (
            tilt,
            (p - Vector3::from(self.commands[i].ref_position)).norm(),
        )
    }
}

/// A UAV upside down or 10 m from its reference is lost even while the numbers stay finite
/// (nothing stops a fall here): the run counts as diverged from then.
pub fn is_lost(tilt_rad: f64, error_m: f64) -> bool {
    tilt_rad > LOST_TILT_RAD || error_m > LOST_ERROR_M
}

/// Per-UAM figures of a run.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct UamMetrics {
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

/// RMS over a run of one UAM's estimate error against the truth.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct EstimateRms {
    pub position_m: f64,
    pub velocity_m_s: f64,
    pub attitude_deg: f64,
}

/// The estimators' error over a run (present when the controllers fly on an estimate).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct EstimatorSummary {
    pub leader: EstimateRms,
    pub follower: EstimateRms,
}

/// Settling of one leader step: time from the step until the error stays within the band.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Settling {
    pub step_time_s: f64,
    /// None if the leader never settled before the next step.
    pub settling_time_s: Option<f64>,
}

pub const SETTLING_BAND_M: f64 = 0.05;

/// A UAV tilted past this (rad) or this far from its reference (m) is lost: the run is
/// reported as diverged from the first period it happens.
pub const LOST_TILT_RAD: f64 = std::f64::consts::FRAC_PI_2;
pub const LOST_ERROR_M: f64 = 10.0;

#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    pub scenario: String,
    pub controller: String,
    pub object: String,
    pub beta: f64,
    pub mode: String,
    pub duration_s: f64,
    pub periods: u64,
    /// The physics sub-step used (chosen by the calibration stage when `physics_dt = "auto"`), s.
    pub physics_dt_s: f64,
    pub diverged: bool,
    pub diverged_at_s: Option<f64>,
    /// Fraction of control periods in which either UAM's mixer limited its command.
    pub saturation_fraction: f64,
    pub leader: UamMetrics,
    pub follower: UamMetrics,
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
    /// Study III: seconds from the start of the yaw turn until both UAVs' yaw first reach
    /// 90 % of the commanded turn (None: never, or no turn in this scenario).
    pub yaw_turn_90_s: Option<f64>,
    /// Peak-to-peaks over the last 2 s of each hold segment (see [`crate::residual`]).
    pub residual_oscillation: Vec<crate::residual::HoldOscillation>,
    /// The controllers' estimate against the truth, when they fly on one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub estimator_rms: Option<EstimatorSummary>,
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
    yaw0: [f64; 2],
    yaw_90_at: Option<f64>,
    lost_at: Option<f64>,
    residual: crate::residual::Residual,
    /// Sums of the squared estimate errors (position, velocity, attitude) and their count.
    est2: [[f64; 3]; 2],
    est_n: u64,
}

impl Metrics {
    /// The metrics of a run of `scenario` from the plant's state `start`.
    pub fn new(start: &PlantFacts, scenario: Scenario) -> Metrics {
        let [(pl, ql), (pf, qf)] = start.poses;
        let yaw0 = ql.euler_angles().2;
        let yaw0_f = qf.euler_angles().2;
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
            yaw0: [yaw0, yaw0_f],
            yaw_90_at: None,
            lost_at: None,
            residual: crate::residual::Residual::new(&scenario),
            est2: [[0.0; 3]; 2],
            est_n: 0,
        }
    }

    /// Takes this tick's record.
    pub fn update(&mut self, rec: &TickRecord) {
        let t = rec.t;
        // The script's clock: the steps, the turn and the holds are its times.
        let ts = self.scenario.script_time(t);
        let mut pos = [Vector3::zeros(); 2];
        let mut yaw_l = 0.0;
        let mut turned = true;
        let mut ch = [[0.0; 13]; 2];
        for i in 0..2 {
            let s = &rec.states[i];
            let p = Vector3::from(s.position);
            pos[i] = p;
            let (roll, pitch, yaw) = rec.attitude[i];
            ch[i][..3].copy_from_slice(&s.position);
            ch[i][3..6].copy_from_slice(&rec.commands[i].ref_position);
            ch[i][6..9].copy_from_slice(&[roll, pitch, yaw]);
            ch[i][9..13].copy_from_slice(&rec.rotor_speed[i]);
            if i == 0 {
                yaw_l = yaw;
            }
            turned &= uam_control::wrap(yaw - self.yaw0[i]) >= 0.9 * STUDY3_YAW_RAD;
            let (tilt, e) = rec.tilt_and_error(i);
            self.err2[i] += e * e;
            self.err_max[i] = self.err_max[i].max(e);
            self.tilt_max[i] = self.tilt_max[i].max(tilt);
            if self.lost_at.is_none() && is_lost(tilt, e) {
                self.lost_at = Some(t);
            }
            if i == 0 {
                for (k, t0) in self.scenario.kind.step_times().iter().enumerate().take(8) {
                    let next = self
                        .scenario
                        .kind
                        .step_times()
                        .get(k + 1)
                        .copied()
                        .unwrap_or(f64::INFINITY);
                    if ts >= *t0 && ts < next && e > SETTLING_BAND_M {
                        self.last_outside[k] = ts;
                    }
                }
            }
        }
        if self.scenario.kind == ScenarioKind::Study3
            && ts >= STUDY3_YAW_START_S
            && turned
            && self.yaw_90_at.is_none()
        {
            self.yaw_90_at = Some(ts - STUDY3_YAW_START_S);
        }
        self.residual.update(ts, &ch);
        if let Some(e) = rec.estimate_error {
            for i in 0..2 {
                for k in 0..3 {
                    self.est2[i][k] += e[i][k] * e[i][k];
                }
            }
            self.est_n += 1;
        }
        if rec.saturated[0] || rec.saturated[1] {
            self.sat_any += 1;
        }
        let expected = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_l) * self.offset0;
        let f = (pos[1] - pos[0] - expected).norm();
        self.form2 += f * f;
        self.form_max = self.form_max.max(f);
        let fi = rec.internal_force;
        self.fi2 += fi * fi;
        self.fi_max = self.fi_max.max(fi.abs());
        if self.periods > 1 {
            self.fsum_max = self
                .fsum_max
                .max((rec.force_sum_z - rec.force_sum_expected_z).abs());
        }
        self.periods += 1;
    }

    /// The run's summary, from the metrics and the plant's facts at its `end`.
    #[allow(clippy::too_many_arguments)]
    pub fn summary(
        &self,
        end: &PlantFacts,
        controller: &str,
        beta: f64,
        mode: &str,
        diverged_at: Option<f64>,
        wall_s: f64,
    ) -> RunSummary {
        let n = self.periods.max(1) as f64;
        let uam = |i: usize, st: &PortStats| UamMetrics {
            rms_position_error_m: (self.err2[i] / n).sqrt(),
            max_position_error_m: self.err_max[i],
            saturation_fraction: st.saturated_periods as f64 / n,
            failsafe_entries: st.failsafe_entries,
            failsafe_periods: st.failsafe_periods,
            commands_accepted: st.accepted,
            commands_rejected: st.rejected.total(),
            commands_missing: st.missing,
            max_tilt_rad: self.tilt_max[i],
        };
        let steps = self.scenario.kind.step_times();
        let t_end = self.scenario.script_time(end.time_s);
        // Only the steps the run flew: a step at or after its end never happened.
        let leader_settling = steps
            .iter()
            .enumerate()
            .take(8)
            .take_while(|(_, t0)| **t0 < t_end - 1e-9)
            .map(|(k, t0)| {
                // A step's window ends at the next step, or at the end of the run.
                let end = steps.get(k + 1).map_or(t_end, |next| next.min(t_end));
                let last = self.last_outside[k];
                // Still outside within the final 0.1 s of the window: not settled.
                let settled = last < end - 0.1;
                Settling {
                    step_time_s: *t0,
                    settling_time_s: settled.then(|| (last - t0).max(0.0)),
                }
            })
            .collect();
        let sim_s = end.time_s;
        RunSummary {
            scenario: self.scenario.kind.name().to_string(),
            controller: controller.to_string(),
            object: format!("{:?}", end.object).to_lowercase(),
            beta,
            mode: mode.to_string(),
            duration_s: sim_s,
            periods: self.periods,
            physics_dt_s: end.physics_dt_s,
            diverged: diverged_at.is_some() || self.lost_at.is_some(),
            diverged_at_s: match (diverged_at, self.lost_at) {
                (Some(a), Some(b)) => Some(a.min(b)),
                (a, b) => a.or(b),
            },
            saturation_fraction: self.sat_any as f64 / n,
            leader: uam(0, &end.stats[0]),
            follower: uam(1, &end.stats[1]),
            formation_rms_m: (self.form2 / n).sqrt(),
            formation_max_m: self.form_max,
            internal_force_rms_n: (self.fi2 / n).sqrt(),
            internal_force_max_n: self.fi_max,
            force_sum_error_max_n: self.fsum_max,
            leader_settling,
            yaw_turn_90_s: self.yaw_90_at,
            residual_oscillation: self.residual.report(),
            estimator_rms: self.estimator_rms(),
            wall_s,
            realtime_factor: if wall_s > 0.0 {
                sim_s / wall_s
            } else {
                f64::INFINITY
            },
        }
    }
}

impl Metrics {
    fn estimator_rms(&self) -> Option<EstimatorSummary> {
        if self.est_n == 0 {
            return None;
        }
        let n = self.est_n as f64;
        let rms = |i: usize| EstimateRms {
            position_m: (self.est2[i][0] / n).sqrt(),
            velocity_m_s: (self.est2[i][1] / n).sqrt(),
            attitude_deg: (self.est2[i][2] / n).sqrt().to_degrees(),
        };
        Some(EstimatorSummary {
            leader: rms(0),
            follower: rms(1),
        })
    }
}

impl RunSummary {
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
            + &self.estimator_line()
    }

    /// The estimators' RMS error, one line (empty when the controllers fly on the truth).
    fn estimator_line(&self) -> String {
        let Some(e) = &self.estimator_rms else {
            return String::new();
        };
        let f = |r: &EstimateRms| {
            format!(
                "pos {:.2} mm, vel {:.2} cm/s, att {:.3} deg",
                r.position_m * 1e3,
                r.velocity_m_s * 1e2,
                r.attitude_deg
            )
        };
        format!(
            "\n  estimator rms error: leader {}; follower {}",
            f(&e.leader),
            f(&e.follower)
        )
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

/// Roll, pitch, yaw of a state's attitude (the trajectory's columns).
pub fn euler(s: &StateV2) -> (f64, f64, f64) {
    UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        s.quaternion[0],
        s.quaternion[1],
        s.quaternion[2],
        s.quaternion[3],
    ))
    .euler_angles()
}
