//! The channels of a run on one Foxglove context (an MCAP file or the live server behind it),
//! and how one trajectory row is logged on them. The same code feeds both, so the live view
//! shows exactly what the file holds.

use std::sync::Arc;

use foxglove::messages::{FrameTransforms, SceneUpdate};
use foxglove::{Channel, ChannelBuilder, Context};

use super::messages::{Object, Rpy, UamCommand, UamState, Vec3};
use super::row::{Sample, SideSample};
use super::scene::SceneBuilder;
use uam_model::params::Params;

/// Topics, in order: typed messages at the full logging rate, then the 3D panel's three (the
/// fixed geometry on a topic of its own: a player that seeks reads back only each topic's last
/// message before the new time).
pub const CHANNELS: [&str; 8] = [
    "/leader/state",
    "/follower/state",
    "/leader/command",
    "/follower/command",
    "/object",
    "/tf",
    "/scene",
    "/scene/fixed",
];

/// `/scene/fixed` goes out with the first `/scene` message and then once in this many (1 Hz
/// in a file; a live viewer that connects late draws the geometry within this many messages).
pub const FIXED_EVERY: u64 = 100;

/// Log time of a row: the run's wall-clock start plus the simulation time, epoch ns (a NaN
/// or negative time, a corrupt row, is clamped to the start).
pub fn log_time_ns(start_unix_ns: u64, t: f64) -> u64 {
    start_unix_ns + (t * 1e9).round().max(0.0) as u64
}

pub struct RunChannels {
    state: [Channel<UamState>; 2],
    command: [Channel<UamCommand>; 2],
    object: Channel<Object>,
    tf: Channel<FrameTransforms>,
    scene: Channel<SceneUpdate>,
    fixed: Channel<SceneUpdate>,
    /// `/scene` messages logged so far.
    scenes: u64,
    builder: SceneBuilder,
}

fn state(t: f64, s: &SideSample, n: usize) -> UamState {
    UamState {
        t,
        position: s.position.into(),
        rpy: Rpy {
            roll: s.rpy[0],
            pitch: s.rpy[1],
            yaw: s.rpy[2],
        },
        velocity: s.velocity.into(),
        angular_velocity: s.omega.into(),
        q: s.q[..n].to_vec(),
        qdot: s.qd[..n].to_vec(),
        force: s.force.into(),
        torque: s.torque.into(),
        failsafe: s.failsafe,
    }
}

fn command(t: f64, s: &SideSample) -> UamCommand {
    let e = [0, 1, 2].map(|k| s.position_ref[k] - s.position[k]);
    UamCommand {
        t,
        reference_position: s.position_ref.into(),
        reference_yaw: s.yaw_ref,
        tracking_error: Vec3::from(e),
        tracking_error_norm: (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt(),
        rotor_speeds: s.rotors.to_vec(),
        saturated: s.saturated,
    }
}

impl RunChannels {
    /// The channels on `ctx` for a pair with the parameters `p`.
    pub fn new(ctx: &Arc<Context>, p: &Params) -> RunChannels {
        let b = |topic: &str| ChannelBuilder::new(topic).context(ctx);
        RunChannels {
            state: [b(CHANNELS[0]).build(), b(CHANNELS[1]).build()],
            command: [b(CHANNELS[2]).build(), b(CHANNELS[3]).build()],
            object: b(CHANNELS[4]).build(),
            tf: b(CHANNELS[5]).build(),
            scene: b(CHANNELS[6]).build(),
            fixed: b(CHANNELS[7]).build(),
            scenes: 0,
            builder: SceneBuilder::new(p),
        }
    }

    pub fn builder(&mut self) -> &mut SceneBuilder {
        &mut self.builder
    }

    /// The typed messages of one row (the Plot panel's data).
    pub fn log_data(&self, s: &Sample, ns: u64) {
        let n = s.n_joints;
        for i in 0..2 {
            self.state[i].log_with_time(&state(s.t, &s.sides[i], n), ns);
            self.command[i].log_with_time(&command(s.t, &s.sides[i]), ns);
        }
        self.object.log_with_time(
            &Object {
                t: s.t,
                beam_position: s.beam_position.into(),
                internal_force: s.internal_force,
                force_sum_z: s.force_sum_z,
                force_sum_expected_z: s.force_sum_expected_z,
            },
            ns,
        );
    }

    /// The 3D panel's messages of one row: every frame's transform, what changed in the
    /// scene, and now and then the fixed geometry.
    pub fn log_scene(&mut self, s: &Sample, ns: u64) {
        let tf = self.builder.transforms(s, ns);
        self.tf.log_with_time(&tf, ns);
        if self.scenes.is_multiple_of(FIXED_EVERY) {
            self.fixed.log_with_time(&self.builder.fixed(ns), ns);
        }
        self.scenes += 1;
        let scene = self.builder.scene(s, ns);
        self.scene.log_with_time(&scene, ns);
    }
}
