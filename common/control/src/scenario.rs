//! The paper's scenarios (Sec. IV) as leader references.

use nalgebra::Vector3;
use std::f64::consts::PI;

use uam_model::params::Params;

pub use crate::reference::Reference;
use crate::waypoints::WaypointPath;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ScenarioKind {
    /// Hold the start pose.
    Hover,
    /// Study I: 1 m steps, +y at 0 s, +x at 5 s, -y at 10 s; 15 s.
    Study1,
    /// Study II: a sinusoid in x and y at 2 m height (our choice: x = A sin(wt),
    /// y = A (1 - cos(wt)), A = 0.5 m, period 10 s, two periods).
    Study2,
    /// Study III: 0.5 m steps in z, x, y at 0, 5, 10 s, then a yaw command of 45 deg at 15 s,
    /// shaped as a smoothstep over 8 s, and 3 s of hold; 26 s. Turning the pair drags the
    /// follower's admittance damper (1/beta) around a 1 m lever: it takes L^2/beta = 1 N m s
    /// per rad/s of yaw torque at beta = 1, and four rotors at hover thrust give at most
    /// ~0.195 N m, so the turn's peak rate must stay below ~0.2 rad/s (over 5 s it is 0.236
    /// and the mixer drops yaw in 1.2% of periods; docs/RESULTS.md).
    Study3,
    /// One 1 m step in x at 0 s; 6 s (used by tests).
    Step,
    /// Hold the start pose and fly to each setpoint given at run time (`uam run --ros2`:
    /// a ROS 2 topic, [`crate::setpoint`]); 30 s.
    Setpoint,
    /// Waypoints from a file (`--trajectory FILE`, [`crate::waypoints`]); its last
    /// waypoint's time plus [`TRAJECTORY_SETTLE_S`]. Not a `--scenario` choice: the file
    /// selects it.
    #[value(skip)]
    Trajectory,
}

/// How long a file's path is held after its last waypoint, s (the pair settles; the figures
/// show that it does).
pub const TRAJECTORY_SETTLE_S: f64 = 3.0;

impl ScenarioKind {
    pub fn name(self) -> &'static str {
        match self {
            ScenarioKind::Hover => "hover",
            ScenarioKind::Study1 => "study1",
            ScenarioKind::Study2 => "study2",
            ScenarioKind::Study3 => "study3",
            ScenarioKind::Step => "step",
            ScenarioKind::Setpoint => "setpoint",
            ScenarioKind::Trajectory => "trajectory",
        }
    }

    /// Default duration, s (a trajectory's comes from its file: [`Scenario::with_trajectory`]).
    pub fn duration_s(self) -> f64 {
        match self {
            ScenarioKind::Hover => 10.0,
            ScenarioKind::Study1 => 15.0,
            ScenarioKind::Study2 => 20.0,
            ScenarioKind::Study3 => 26.0,
            ScenarioKind::Step => 6.0,
            ScenarioKind::Setpoint => 30.0,
            ScenarioKind::Trajectory => TRAJECTORY_SETTLE_S,
        }
    }

    /// Segments `[from, to)` in which the leader's reference is constant (the residual
    /// oscillation is judged at their ends); `to` is clipped to the run's duration.
    pub fn holds(self) -> &'static [(f64, f64)] {
        match self {
            ScenarioKind::Hover | ScenarioKind::Step => &[(0.0, f64::INFINITY)],
            ScenarioKind::Study1 => &[(0.0, 5.0), (5.0, 10.0), (10.0, f64::INFINITY)],
            // The yaw turn runs 15-23 s, then the pair holds.
            ScenarioKind::Study3 => &[(0.0, 5.0), (5.0, 10.0), (10.0, 15.0), (23.0, f64::INFINITY)],
            // A sinusoid has no hold; a file's final hold depends on the file (not judged yet).
            ScenarioKind::Study2 | ScenarioKind::Trajectory | ScenarioKind::Setpoint => &[],
        }
    }

    /// Times at which a step starts (for settling-time metrics).
    pub fn step_times(self) -> &'static [f64] {
        match self {
            ScenarioKind::Study1 => &[0.0, 5.0, 10.0],
            // The yaw manoeuvre at 15 s is not a position step; it is judged by the yaw reached.
            ScenarioKind::Study3 => &[0.0, 5.0, 10.0],
            ScenarioKind::Step => &[0.0],
            _ => &[],
        }
    }
}

/// A scenario anchored at the leader's start pose.
#[derive(Debug, Clone, Copy)]
pub struct Scenario {
    pub kind: ScenarioKind,
    pub origin: Vector3<f64>,
    pub yaw0: f64,
    pub duration_s: f64,
    /// The file's path when `kind` is [`ScenarioKind::Trajectory`]. Loaded once per process
    /// and kept for its lifetime, so a scenario stays a plain `Copy` value the loops pass
    /// around.
    pub trajectory: Option<&'static WaypointPath>,
    /// The reference set from outside at each step (`--scenario setpoint`), over the rest.
    pub live: Option<Reference>,
    /// Seconds the team hovers at its start before the script's clock starts: with raw
    /// sensor samples the wrist sensors are zeroed there (`wrench_tare_s`), as a lab zeroes
    /// them before the first step; with the truth none.
    pub hold_s: f64,
}

pub const STUDY2_AMPLITUDE_M: f64 = 0.5;
pub const STUDY2_PERIOD_S: f64 = 10.0;
pub const STUDY3_YAW_RAD: f64 = PI / 4.0;
pub const STUDY3_YAW_RAMP_S: f64 = 8.0;
pub const STUDY3_YAW_START_S: f64 = 15.0;

impl Scenario {
    pub fn new(kind: ScenarioKind, origin: Vector3<f64>, yaw0: f64) -> Scenario {
        Scenario {
            kind,
            origin,
            yaw0,
            duration_s: kind.duration_s(),
            trajectory: None,
            live: None,
            hold_s: 0.0,
        }
    }

    /// The path of a trajectory file, held for [`TRAJECTORY_SETTLE_S`] after its end.
    pub fn with_trajectory(tr: &'static WaypointPath, origin: Vector3<f64>, yaw0: f64) -> Scenario {
        Scenario {
            kind: ScenarioKind::Trajectory,
            origin,
            yaw0,
            duration_s: tr.end_time() + TRAJECTORY_SETTLE_S,
            trajectory: Some(tr),
            live: None,
            hold_s: 0.0,
        }
    }

    /// The script's time at run time `t`: zero through the start's hold.
    pub fn script_time(&self, t: f64) -> f64 {
        (t - self.hold_s).max(0.0)
    }

    pub fn reference(&self, t: f64) -> Reference {
        if let Some(r) = self.live {
            return r;
        }
        if t < self.hold_s {
            // Hovering at the start, where every run begins (a step at 0 s comes after).
            return Reference {
                position: self.origin,
                velocity: Vector3::zeros(),
                acceleration: Vector3::zeros(),
                yaw: self.yaw0,
                yaw_rate: 0.0,
            };
        }
        self.scripted(self.script_time(t))
    }

    /// The script's reference at its own time `t`.
    fn scripted(&self, t: f64) -> Reference {
        if let Some(tr) = self.trajectory {
            return tr.reference(&self.origin, self.yaw0, t);
        }
        let z = Vector3::zeros();
        let step = |t0: f64| if t >= t0 { 1.0 } else { 0.0 };
        let (offset, vel, acc, yaw) = match self.kind {
            ScenarioKind::Hover => (z, z, z, 0.0),
            ScenarioKind::Study1 => (
                Vector3::new(step(5.0), step(0.0) - step(10.0), 0.0),
                z,
                z,
                0.0,
            ),
            ScenarioKind::Study2 => {
                let (a, w) = (STUDY2_AMPLITUDE_M, 2.0 * PI / STUDY2_PERIOD_S);
                let (s, c) = (w * t).sin_cos();
                (
                    Vector3::new(a * s, a * (1.0 - c), 0.0),
                    Vector3::new(a * w * c, a * w * s, 0.0),
                    Vector3::new(-a * w * w * s, a * w * w * c, 0.0),
                    0.0,
                )
            }
            ScenarioKind::Study3 => {
                let tau = ((t - STUDY3_YAW_START_S) / STUDY3_YAW_RAMP_S).clamp(0.0, 1.0);
                let yaw = STUDY3_YAW_RAD * tau * tau * (3.0 - 2.0 * tau);
                let rate = STUDY3_YAW_RAD * 6.0 * tau * (1.0 - tau) / STUDY3_YAW_RAMP_S;
                let r = Reference {
                    position: self.origin
                        + Vector3::new(0.5 * step(5.0), 0.5 * step(10.0), 0.5 * step(0.0)),
                    velocity: z,
                    acceleration: z,
                    yaw: self.yaw0 + yaw,
                    yaw_rate: rate,
                };
                return r;
            }
            ScenarioKind::Step => (Vector3::new(step(0.0), 0.0, 0.0), z, z, 0.0),
            // Until the first setpoint's reference is set: hold the start pose.
            ScenarioKind::Setpoint => (z, z, z, 0.0),
            // Without its file: hold the start pose.
            ScenarioKind::Trajectory => (z, z, z, 0.0),
        };
        Reference {
            position: self.origin + offset,
            velocity: vel,
            acceleration: acc,
            yaw: self.yaw0 + yaw,
            yaw_rate: 0.0,
        }
    }
}

/// What to run.
#[derive(Debug, Clone, Copy)]
pub struct RunSpec {
    pub scenario: ScenarioKind,
    pub law: crate::LeaderLaw,
    /// Overrides the scenario's duration.
    pub duration_s: Option<f64>,
    /// Fly this file's path instead of `scenario` (`--trajectory FILE`).
    pub trajectory: Option<&'static WaypointPath>,
}

impl RunSpec {
    pub fn scenario(&self, p: &Params) -> Scenario {
        let (origin, yaw0) = (
            Vector3::from(p.init.leader_position),
            p.init.yaw_deg.to_radians(),
        );
        let mut s = match self.trajectory {
            Some(tr) => Scenario::with_trajectory(tr, origin, yaw0),
            None => Scenario::new(self.scenario, origin, yaw0),
        };
        if p.raw_samples() {
            s.hold_s = p.control.wrench_tare_s;
        }
        // The whole script is flown after the hold, unless a duration is asked for.
        s.duration_s = self.duration_s.unwrap_or(s.duration_s + s.hold_s);
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use uam_model::params::SensorParams;

    fn spec(kind: ScenarioKind) -> RunSpec {
        RunSpec {
            scenario: kind,
            law: crate::LeaderLaw::Model,
            duration_s: None,
            trajectory: None,
        }
    }

    /// With raw samples the team hovers at its start for the tare, then flies the script on
    /// its own clock (the whole script: the run is longer by the hold); with the truth it
    /// starts at once.
    #[test]
    fn raw_samples_hover_at_the_start_before_the_scripts_clock() {
        let mut p = Params::paper();
        let ideal = spec(ScenarioKind::Study2).scenario(&p);
        assert_eq!(ideal.hold_s, 0.0);
        p.sensors = SensorParams::realistic();
        let s = spec(ScenarioKind::Study2).scenario(&p);
        assert_eq!(s.hold_s, p.control.wrench_tare_s);
        assert_eq!(s.duration_s, ideal.duration_s + s.hold_s);
        let start = s.reference(0.5 * s.hold_s);
        assert_eq!(start.position, s.origin);
        assert_eq!(
            (start.velocity.norm(), start.acceleration.norm()),
            (0.0, 0.0)
        );
        for t in [0.0, 1.3, 7.0] {
            let (a, b) = (s.reference(s.hold_s + t), ideal.reference(t));
            assert_eq!(
                (a.position, a.velocity),
                (b.position, b.velocity),
                "t = {t}"
            );
        }
        // Study I's first step comes after the hold, not during it.
        let s1 = spec(ScenarioKind::Study1).scenario(&p);
        assert_eq!(s1.reference(0.05).position, s1.origin);
        assert_eq!(s1.reference(s1.hold_s).position.y, s1.origin.y + 1.0);
        assert_eq!(s1.script_time(s1.hold_s + 5.0), 5.0);
    }
}
