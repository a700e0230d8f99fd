//! The simulated plant as a system with typed ports: commands in, states out, one control
//! period at a time. `uam sim` and the `uam-plant` process both drive exactly this.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use uam_model::integrate::{rk4_finish, rk4_finish_varying, rk4_step, IntegrateError};
use uam_model::mixer::{Mixed, Mixer};
use uam_model::pair::{BeamView, PairData, PairModel, PairState, UamView};
use uam_model::params::{ObjectModel, Params};
use uam_model::{VecU, G};
use uam_msg::{state_flags, CommandV1, Role, StateV2, MAX_JOINTS};
use uam_tick::PortStats;

use crate::actuation::DelayLine;
use crate::facts::PlantFacts;
use crate::record::{euler, TickRecord};
use crate::rotors::Rotors;
use crate::sensors::Sensors;
use crate::step_choice::StepChoice;
use crate::witness::{EstimateError, Witness};

/// What running a plant can fail on: a physics step the model cannot take (the calibration
/// stage refuses it) or an integration that diverged.
#[derive(Debug, Clone, thiserror::Error)]
pub enum PlantError {
    #[error(transparent)]
    Step(#[from] IntegrateError),
}

/// The plant: the pair's state, what is applied to it, and the failsafe of each UAM.
#[derive(Debug, Clone)]
pub struct Plant {
    pub params: Params,
    pub model: PairModel,
    pub data: PairData,
    pub x: PairState,
    mixer: Mixer,
    /// Inputs the rotors and joints produce this period.
    pub applied: [VecU; 2],
    pub mixed: [Mixed; 2],
    /// Inputs commanded this period; they act `actuation_delay_periods` later.
    commanded: [(VecU, Mixed); 2],
    actuators: DelayLine,
    /// The command last applied (its references are logged).
    pub last_command: [CommandV1; 2],
    /// Tick of the last accepted command.
    last_good_tick: [u64; 2],
    pub failsafe: [bool; 2],
    hold_joints: [[f64; MAX_JOINTS]; 2],
    hold_position: [Vector3<f64>; 2],
    pub stats: [PortStats; 2],
    pub tick: u64,
    pub time_ns: u64,
    period_ns: u64,
    dt: f64,
    /// How `dt` was chosen (`physics_dt = "auto"`: stability and accuracy).
    pub step: StepChoice,
    substeps: u32,
    stale_periods: u64,
    pub rk4_limit_s: f64,
    /// Beam vertical velocity one tick ago, for the measured beam acceleration.
    prev_beam_vz: Option<f64>,
    /// Each UAV's velocity one tick ago, for its specific force.
    prev_velocity: [Option<Vector3<f64>>; 2],
    pub beam_acc_z: f64,
    /// The states of the current tick (`begin_tick`), recorded by `end_tick`.
    states: [StateV2; 2],
    /// What `sense` computed, and at which state: the first RK4 stage reuses it while the
    /// state is unchanged (`data` then still holds that state's kinematics and Jacobians).
    sensed: Option<(PairState, PairState)>,
    /// What the published states carry instead of the truth (`[sensors]`).
    pub sensors: Sensors,
    /// The rotors' speed states (`[actuators]`); `None`: ideal, the mixer's speeds at once.
    pub rotors: Option<Rotors>,
    /// The controllers' estimator run on the published samples (`None`: they carry the truth).
    witness: Option<Witness>,
    /// Its error at the current tick.
    estimate_error: Option<[EstimateError; 2]>,
}

/// Whether two states are equal, element by element (as `==`, on the flat slices: nalgebra's
/// iterator-based `==` costs more than the rest of the check's tick bookkeeping).
fn same(a: &PairState, b: &PairState) -> bool {
    a.as_slice() == b.as_slice()
}

impl Plant {
    /// Builds the pair at its start pose, to integrate at `step` (resolved and checked by the
    /// calibration stage, `crate::step::resolve`).
    pub fn new(params: &Params, step: StepChoice) -> Plant {
        let model = PairModel::new(params);
        let dt = step.dt_s;
        let mut data = PairData::new(&model);
        let x = model.initial;
        let applied = model.hover_inputs(&mut data, &x);
        let mixer = Mixer::new(
            params.uav.thrust_coeff,
            params.uav.drag_coeff,
            params.uav.max_rotor_speed,
        );
        let mixed =
            [0, 1].map(|i| mixer.mix([applied[i][0], applied[i][1], applied[i][2], applied[i][3]]));
        let n = params.n_joints();
        let mut last_command = [CommandV1 {
            n_joints: n as u32,
            ..CommandV1::ZERO
        }; 2];
        for (i, c) in last_command.iter_mut().enumerate() {
            c.role = i as u32;
            let p = UamView::position(&x, i);
            c.ref_position = [p.x, p.y, p.z];
            c.ref_yaw = params.init.yaw_deg.to_radians();
        }
        let trim = [(applied[0], mixed[0]), (applied[1], mixed[1])];
        Plant {
            params: params.clone(),
            mixer,
            applied,
            mixed,
            commanded: trim,
            actuators: DelayLine::new(params.timing.actuation_delay_periods as usize, trim),
            last_command,
            last_good_tick: [0; 2],
            failsafe: [false; 2],
            hold_joints: [[0.0; MAX_JOINTS]; 2],
            hold_position: [Vector3::zeros(); 2],
            stats: [PortStats::default(); 2],
            tick: 0,
            time_ns: 0,
            period_ns: params.control_period_ns(),
            dt,
            step,
            substeps: step.substeps,
            stale_periods: params.timing.stale_periods as u64,
            rk4_limit_s: step.rk4_limit_s,
            prev_beam_vz: None,
            prev_velocity: [None; 2],
            beam_acc_z: 0.0,
            states: [StateV2::ZERO; 2],
            sensed: None,
            sensors: Sensors::new(&params.sensors, params.timing.control_hz, n),
            rotors: Rotors::new(params, [mixed[0].rotor_speed, mixed[1].rotor_speed]),
            witness: Witness::for_run(params),
            estimate_error: None,
            model,
            data,
            x,
        }
    }

    pub fn n_joints(&self) -> usize {
        self.params.n_joints()
    }

    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// The physics sub-step in use (resolved when `physics_dt = "auto"`), s.
    pub fn physics_dt(&self) -> f64 {
        self.dt
    }

    /// The state message of one UAM at the current tick (stamps left zero: the transport sets
    /// them). The wrench is the one the object exerts at this state.
    pub fn state(&mut self, role: Role) -> StateV2 {
        let i = role.index();
        let n = self.n_joints();
        let mut s = StateV2 {
            seq: self.tick + 1,
            sim_time_ns: self.time_ns,
            role: i as u32,
            n_joints: n as u32,
            ..StateV2::ZERO
        };
        let p = UamView::position(&self.x, i);
        let r = UamView::attitude(&self.x, i);
        let nu = UamView::nu(&self.x, i);
        let q = UamView::joints(&self.x, i);
        s.position = [p.x, p.y, p.z];
        let c = r.quaternion().coords;
        s.quaternion = [c.w, c.x, c.y, c.z];
        s.velocity = [nu[0], nu[1], nu[2]];
        s.omega = [nu[3], nu[4], nu[5]];
        for k in 0..n {
            s.q[k] = q[k];
            s.qd[k] = nu[6 + k];
        }
        for k in 0..6 {
            s.wrench[k] = self.data.wrench[i][k];
        }
        if self.failsafe[i] {
            s.flags |= state_flags::FAILSAFE;
        }
        s
    }

    /// Refreshes the object wrenches at the current state (the sensor reading of this tick).
    /// Only the input-independent half of the derivative runs here; the first RK4 stage of
    /// `advance` completes it (the tick computes its derivative once).
    pub fn sense(&mut self) {
        let dx = self.model.sense(&mut self.data, &self.x);
        self.sensed = Some((self.x, dx));
        self.measure_beam();
    }

    /// Offers this period's command of one UAM, already validated by the caller (the plant
    /// loop or the in-process pipeline: each command is validated once); `None`: nothing
    /// fresh and valid arrived. A command is mixed and applied; otherwise the previous inputs
    /// are held until the command is stale, then the UAM enters its failsafe hold.
    pub fn apply(&mut self, role: Role, cmd: Option<&CommandV1>) {
        let i = role.index();
        if let Some(c) = cmd {
            self.last_good_tick[i] = self.tick;
            self.last_command[i] = *c;
            self.stats[i].accepted += 1;
            if self.failsafe[i] {
                // A fresh valid command ends the hold (an autopilot re-entering offboard).
                self.failsafe[i] = false;
            }
            self.set_inputs(i, &c.u, &c.tau);
            return;
        }
        self.stats[i].missing += 1;
        if !self.failsafe[i]
            && self.tick.saturating_sub(self.last_good_tick[i]) >= self.stale_periods
        {
            self.failsafe[i] = true;
            self.stats[i].failsafe_entries += 1;
            self.hold_joints[i] = UamView::joints(&self.x, i);
            self.hold_position[i] = UamView::position(&self.x, i);
        }
        if self.failsafe[i] {
            self.failsafe_hold(i);
        }
    }

    fn set_inputs(&mut self, i: usize, u: &[f64; 4], tau: &[f64; MAX_JOINTS]) {
        let m = self.mixer.mix(*u);
        let mut v = VecU::zeros();
        for k in 0..4 {
            v[k] = m.u[k];
        }
        for k in 0..self.n_joints() {
            v[4 + k] = tau[k];
        }
        self.commanded[i] = (v, m);
    }

    /// The delay line's inputs as states of the closed-loop linearisation: per slot (the next
    /// to act first), per UAM, the UAV's four inputs and the joint torques.
    pub fn delayed_inputs(&self, out: &mut Vec<f64>) {
        let n = 4 + self.n_joints();
        for age in 0..self.actuators.len() {
            for (v, _) in self.actuators.slot(age) {
                out.extend_from_slice(&v.as_slice()[..n]);
            }
        }
    }

    /// Moves delayed input `k` (in [`Plant::delayed_inputs`] order) by `e`; the mixer's
    /// solution for that slot follows.
    pub fn perturb_delayed_input(&mut self, k: usize, e: f64) {
        let n = 4 + self.n_joints();
        let (age, i, c) = (k / (2 * n), (k / n) % 2, k % n);
        let (v, m) = &mut self.actuators.slot_mut(age)[i];
        v[c] += e;
        if c < 4 {
            *m = self.mixer.mix([v[0], v[1], v[2], v[3]]);
        }
    }

    /// Names of the sensing chain's states in the closed-loop linearisation (raw samples
    /// only): each UAV's velocity a period ago (its accelerometer's sample is the velocity's
    /// change over the period), then the sensors' own ([`Sensors::linear_labels`]).
    pub fn sensing_labels(&self) -> Vec<String> {
        if self.sensors.is_ideal() {
            return Vec::new();
        }
        let mut v = Vec::new();
        for who in ["leader", "follower"] {
            for a in ["x", "y", "z"] {
                v.push(format!("{who} velocity a period ago {a}"));
            }
        }
        v.extend(self.sensors.linear_labels());
        v
    }

    /// The sensing chain's states relative to `base`'s, appended.
    pub fn sensing_deviation(&self, base: &Plant, out: &mut Vec<f64>) {
        if self.sensors.is_ideal() {
            return;
        }
        for i in 0..2 {
            let (a, b) = (self.prev_velocity[i], base.prev_velocity[i]);
            let d = a.unwrap_or_default() - b.unwrap_or_default();
            out.extend_from_slice(d.as_slice());
        }
        self.sensors.deviation(&base.sensors, out);
    }

    /// Moves state `k` of [`Plant::sensing_deviation`]'s layout by `e`.
    pub fn perturb_sensing(&mut self, k: usize, e: f64) {
        if k < 6 {
            if let Some(v) = self.prev_velocity[k / 3].as_mut() {
                v[k % 3] += e;
            }
        } else {
            self.sensors.perturb(k - 6, e);
        }
    }

    /// Stops running the controllers' estimator on the published samples (the linearisation
    /// steps copies of the plant thousands of times and reads no estimate error).
    pub(crate) fn drop_witness(&mut self) {
        self.witness = None;
        self.estimate_error = None;
    }

    /// Passes this period's commanded inputs through the actuators' delay line: what comes
    /// out acts during this period. Inputs held (no fresh command) are commanded again.
    fn actuate(&mut self) {
        let acting = self.actuators.push(self.commanded);
        for (i, (v, m)) in acting.into_iter().enumerate() {
            self.applied[i] = v;
            self.mixed[i] = m;
        }
    }

    /// The hold an autopilot falls back to on offboard loss: level the UAV, hold yaw, hold the
    /// altitude it had, keep the arm's servos at their last angles. Uses the true state.
    fn failsafe_hold(&mut self, i: usize) {
        let p = &self.params;
        let r = UamView::attitude(&self.x, i);
        let nu = UamView::nu(&self.x, i);
        let pos = UamView::position(&self.x, i);
        let (roll, pitch, _) = r.euler_angles();
        let mass = self.model.uam[i].total_mass + p.load_share_mass();
        let ez = self.hold_position[i].z - pos.z;
        let tilt = (roll.cos() * pitch.cos()).max(0.5);
        let thrust = mass * (G + 4.0 * ez - 4.0 * nu[2]) / tilt;
        let ixx = p.uav.inertia[0];
        let iyy = p.uav.inertia[1];
        let izz = p.uav.inertia[2];
        let la = p.uav.arm_length;
        let u2 = ixx / la * (-100.0 * roll - 18.0 * nu[3]);
        let u3 = iyy / la * (-100.0 * pitch - 18.0 * nu[4]);
        let u4 = izz * (-8.0 * nu[5]);
        let q = UamView::joints(&self.x, i);
        let mut tau = [0.0; MAX_JOINTS];
        for k in 0..self.n_joints() {
            tau[k] = 2.0 * (self.hold_joints[i][k] - q[k]) - 0.2 * nu[6 + k];
        }
        self.set_inputs(i, &[thrust, u2, u3, u4], &tau);
        self.stats[i].failsafe_periods += 1;
    }

    /// Integrates one control period (RK4 sub-steps, inputs held) and advances the clock.
    pub fn advance(&mut self) -> Result<(), IntegrateError> {
        for i in 0..2 {
            if self.mixed[i].saturated() {
                self.stats[i].saturated_periods += 1;
            }
        }
        let sensed = self.sensed.take();
        if self.rotors.is_some() {
            return self.advance_lagged(sensed);
        }
        for s in 0..self.substeps {
            let stepped = match sensed {
                Some((x0, dx)) if s == 0 && same(&x0, &self.x) => self
                    .model
                    .derivative_sensed(&mut self.data, &self.x, &self.applied, dx)
                    .and_then(|k1| {
                        rk4_finish(
                            &self.model,
                            &mut self.data,
                            &mut self.x,
                            &self.applied,
                            self.dt,
                            k1,
                        )
                    }),
                _ => rk4_step(
                    &self.model,
                    &mut self.data,
                    &mut self.x,
                    &self.applied,
                    self.dt,
                ),
            };
            if stepped.is_none() {
                return Err(IntegrateError::Diverged { t: self.time_s() });
            }
        }
        self.tick += 1;
        self.time_ns += self.period_ns;
        Ok(())
    }

    /// `advance` with rotor states: each sub-step the ESCs take the mixer's speeds, the
    /// rotors move in closed form and RK4 sees their thrust at its stage times
    /// (`crate::rotors`).
    fn advance_lagged(
        &mut self,
        sensed: Option<(PairState, PairState)>,
    ) -> Result<(), IntegrateError> {
        let commanded = [self.mixed[0].rotor_speed, self.mixed[1].rotor_speed];
        let h = self.dt;
        for s in 0..self.substeps {
            let rotors = self.rotors.as_mut().expect("lagged rotors");
            rotors.offer(commanded, self.tick * self.substeps as u64 + s as u64, h);
            let u = [0.0, h / 2.0, h].map(|t| rotors.inputs_after(&self.applied, t));
            let k1 = match sensed {
                Some((x0, dx)) if s == 0 && same(&x0, &self.x) => {
                    self.model
                        .derivative_sensed(&mut self.data, &self.x, &u[0], dx)
                }
                _ => self.model.derivative(&mut self.data, &self.x, &u[0]),
            };
            let stepped = k1.and_then(|k1| {
                let stages = [&u[0], &u[1], &u[2]];
                rk4_finish_varying(&self.model, &mut self.data, &mut self.x, stages, h, k1)
            });
            if stepped.is_none() {
                return Err(IntegrateError::Diverged { t: self.time_s() });
            }
            if let Some(r) = self.rotors.as_mut() {
                r.advance(h);
            }
        }
        self.tick += 1;
        self.time_ns += self.period_ns;
        Ok(())
    }

    pub fn time_s(&self) -> f64 {
        self.time_ns as f64 * 1e-9
    }

    /// UAV position and yaw of one UAM.
    pub fn pose(&self, i: usize) -> (Vector3<f64>, UnitQuaternion<f64>) {
        (UamView::position(&self.x, i), UamView::attitude(&self.x, i))
    }

    /// What the run's metrics read of the plant now, besides its tick records.
    pub fn facts(&self) -> PlantFacts {
        PlantFacts {
            time_s: self.time_s(),
            physics_dt_s: self.dt,
            object: self.model.object,
            poses: [self.pose(0), self.pose(1)],
            stats: self.stats,
        }
    }

    /// Expected `F_z^l + F_z^f`: `-m_l (a_o,z + g)` (exerted on the grippers, z up), with the
    /// beam's acceleration measured as a backward difference of its velocity across ticks,
    /// independent of the wrenches; for the massless `spring` object it is `-m_l g` by
    /// construction (errata 10).
    pub fn force_sum_expected_z(&self) -> f64 {
        -2.0 * self.params.load_share_mass() * (self.beam_acc_z + G)
    }

    /// Updates the measured beam acceleration; call once per tick after `sense`.
    fn measure_beam(&mut self) {
        if self.model.object == ObjectModel::Rigid {
            let vz = BeamView::velocity(&self.x).z;
            if let Some(prev) = self.prev_beam_vz {
                self.beam_acc_z = (vz - prev) / (self.period_ns as f64 * 1e-9);
            }
            self.prev_beam_vz = Some(vz);
        }
    }
}

impl Plant {
    /// First half of a tick: sense the object's wrench at the current state and publish both
    /// UAMs' states as the sensors measure them (the record keeps the true ones).
    pub fn begin_tick(&mut self) -> [StateV2; 2] {
        self.sense();
        self.states = [self.state(Role::Leader), self.state(Role::Follower)];
        self.specific_force();
        let published = self.sensors.measure(self.tick, &self.states);
        if let Some(w) = self.witness.as_mut() {
            self.estimate_error = Some(w.observe(&published, &self.states));
        }
        published
    }

    /// The true specific force of each UAV, body frame, over the period that ends now (what
    /// an integrating accelerometer reports): the velocity change over the period, less
    /// gravity, in the body axes of the current attitude. Zero acceleration at the first tick.
    fn specific_force(&mut self) {
        let period = self.period_ns as f64 * 1e-9;
        for (i, s) in self.states.iter_mut().enumerate() {
            let v = Vector3::from(s.velocity);
            let a = self.prev_velocity[i].map_or(Vector3::zeros(), |p| (v - p) / period);
            self.prev_velocity[i] = Some(v);
            let [w, x, y, z] = s.quaternion;
            let r = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
            let f = r.inverse_transform_vector(&(a + Vector3::new(0.0, 0.0, G)));
            s.accel = [f.x, f.y, f.z];
            s.pose_time_ns = s.sim_time_ns;
            s.pose_seq = s.seq;
        }
    }

    /// Second half: apply whatever commands arrived (validated by the caller; stale ones
    /// lead to failsafe), take this tick's record, integrate one period. The record is
    /// returned also when the integration diverged (the error says so): the metrics count the
    /// tick, the trajectory does not.
    pub fn end_tick(
        &mut self,
        cmds: [Option<&CommandV1>; 2],
    ) -> (TickRecord, Result<(), IntegrateError>) {
        self.apply(Role::Leader, cmds[0]);
        self.apply(Role::Follower, cmds[1]);
        self.actuate();
        let rec = self.record();
        (rec, self.advance())
    }

    /// The record of the current tick (after `sense` and `apply`, before `advance`).
    fn record(&mut self) -> TickRecord {
        let mut states = self.states;
        for (i, s) in states.iter_mut().enumerate() {
            // The failsafe flag as of after `apply` (the published one is a tick older).
            if self.failsafe[i] {
                s.flags |= state_flags::FAILSAFE;
            } else {
                s.flags &= !state_flags::FAILSAFE;
            }
        }
        // The gripper points `sense` left in the workspace at this very state (the tick
        // computes kinematics once).
        let g = match self.sensed {
            Some((x0, _)) if same(&x0, &self.x) => [
                self.data.uam[0].tool_position,
                self.data.uam[1].tool_position,
            ],
            _ => {
                let g = self.model.grippers(&mut self.data, &self.x);
                [g[0].0, g[1].0]
            }
        };
        let beam = match self.model.object {
            ObjectModel::Rigid => BeamView::position(&self.x),
            ObjectModel::Spring | ObjectModel::None => (g[0] + g[1]) / 2.0,
        };
        let axis = (g[0] - g[1]).normalize();
        let fl = self.data.wrench[0].fixed_rows::<3>(0).into_owned();
        let ff = self.data.wrench[1].fixed_rows::<3>(0).into_owned();
        TickRecord {
            t: self.time_s(),
            n_joints: self.n_joints(),
            attitude: [euler(&states[0]), euler(&states[1])],
            states,
            commands: self.last_command,
            rotor_speed: [self.mixed[0].rotor_speed, self.mixed[1].rotor_speed],
            rotor_state: self.rotors.as_ref().map(|r| r.speed),
            estimate_error: self.estimate_error,
            saturated: [self.mixed[0].saturated(), self.mixed[1].saturated()],
            failsafe: self.failsafe,
            beam_position: [beam.x, beam.y, beam.z],
            internal_force: 0.5 * (ff - fl).dot(&axis),
            force_sum_z: self.data.wrench[0][2] + self.data.wrench[1][2],
            force_sum_expected_z: self.force_sum_expected_z(),
        }
    }

    /// Periods in a run of `duration_s`.
    pub fn ticks_for(&self, duration_s: f64) -> u64 {
        (duration_s * 1e9 / self.period_ns as f64).round() as u64
    }
}
