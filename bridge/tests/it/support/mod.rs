//! The rig the bridge's loopback tests share: two fake autopilots and two fake arm/wrench
//! adapters on ephemeral loopback ports, a bridge config pointing at them, the backend driven
//! directly (bring_up / begin_tick / end_tick / finish), without iceoryx2. A vehicle's link is
//! `udpout` (its fake listens and exists first) or `udpin` (the bridge listens on an ephemeral
//! port and the fake, started after the bridge, sends to it first, as PX4 meets a companion
//! computer).

#![allow(dead_code)]

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use uam_bridge_mavlink::fake::{FakeAdapter, FakeAutopilot, FakeConfig};
use uam_bridge_mavlink::{BridgeConfig, MavlinkBackend};
use uam_model::params::Params;
use uam_msg::{CommandV1, Role, StateV2};

pub struct Rig {
    pub bridge: MavlinkBackend,
    pub ap: [FakeAutopilot; 2],
    pub adapter: [FakeAdapter; 2],
    pub cfg: BridgeConfig,
    pub params: Params,
}

pub struct Opts {
    pub setpoint_hz: f64,
    pub telemetry_ms: u64,
    /// The fakes' offboard rule: at least this many setpoints within the last
    /// `offboard_window_ms` before OFFBOARD (PX4: 2 within 500 ms).
    pub min_setpoints: usize,
    pub offboard_window_ms: u64,
    /// Per role (leader, follower): a `udpin` link instead of `udpout`.
    pub udpin: [bool; 2],
    /// The fakes send their first frame this long after starting.
    pub first_frame_ms: u64,
    /// The fakes leave the first N OFFBOARD requests unanswered, answer the next M
    /// TEMPORARILY_REJECTED.
    pub unanswered_offboard: u32,
    pub reject_offboard: u32,
    /// Per role: the fake answers OFFBOARD DENIED.
    pub deny_offboard: [bool; 2],
    pub leader_silent: bool,
    pub extra: &'static str,
    pub failsafe: &'static str,
    /// The fakes' HEARTBEAT rate (PX4: 1 Hz) and which one of each they lose (1-based; 0 none).
    pub heartbeat_hz: f64,
    pub drop_heartbeat: u64,
    /// `[bringup]` lines replacing the defaults below (empty: the defaults).
    pub bringup: &'static str,
    /// The fakes' signing (key, link id), applied to both.
    pub fake_signing: Option<([u8; 32], u8)>,
    /// The fakes acknowledge arming but stay disarmed.
    pub ack_arm_only: bool,
    /// `timeouts.heartbeat_ms`.
    pub heartbeat_timeout_ms: u64,
}

impl Default for Opts {
    fn default() -> Self {
        Opts {
            setpoint_hz: 200.0,
            telemetry_ms: 300,
            min_setpoints: 10,
            offboard_window_ms: 500,
            udpin: [false; 2],
            first_frame_ms: 0,
            unanswered_offboard: 0,
            reject_offboard: 0,
            deny_offboard: [false; 2],
            leader_silent: false,
            extra: "",
            failsafe: "action = \"hover_then_land\"\nhover_thrust = 0.45\nhover_hold_s = 0.2\n",
            heartbeat_hz: 5.0,
            drop_heartbeat: 0,
            bringup: "",
            fake_signing: None,
            ack_arm_only: false,
            heartbeat_timeout_ms: 1500,
        }
    }
}

/// The bridge's config: each vehicle `udpout` to its fake's address, or (none) `udpin` on an
/// ephemeral loopback port.
pub fn config_text(o: &Opts, ap: [Option<SocketAddr>; 2], ad: &[FakeAdapter; 2]) -> String {
    let mut s = format!(
        "setpoint_hz = {}\ntelemetry_hz = 100.0\n{}\n\
         [timeouts]\nheartbeat_ms = {}\ntelemetry_ms = {}\njoints_ms = 300\nwrench_ms = 300\nwatchdog_ms = 100\n\
         [bringup]\n{}\n\
         [failsafe]\n{}on_finish = true\nfinish_wait_ms = 1000\n",
        o.setpoint_hz,
        o.extra,
        o.heartbeat_timeout_ms,
        o.telemetry_ms,
        if o.bringup.is_empty() {
            "heartbeat_wait_ms = 2000\ntelemetry_wait_ms = 2000\nack_timeout_ms = 300\nretries = 3\n\
             stream_before_offboard_ms = 300\nset_offboard = true\narm = true"
        } else {
            o.bringup
        },
        o.failsafe
    );
    for (i, role) in ["leader", "follower"].iter().enumerate() {
        s += &format!(
            "[[uam]]\nrole = \"{role}\"\nmavlink = \"{}\"\nsystem_id = {}\n\
             max_thrust_n = 40.0\nmax_roll_torque_nm = 2.0\nmax_pitch_torque_nm = 1.5\nmax_yaw_torque_nm = 0.5\n\
             origin_enu_m = [{}, 0.0, 0.0]\n\
             arm = {{ listen = \"127.0.0.1:0\", send_to = \"{}\" }}\n\
             wrench = {{ listen = \"127.0.0.1:0\", sensor_rpy_deg = [0.0, 0.0, {}] }}\n",
            match ap[i] {
                Some(a) => format!("udpout:{a}"),
                None => "udpin:127.0.0.1:0".to_string(),
            },
            i + 1,
            10.0 * i as f64,
            ad[i].torque_addr,
            90.0 * i as f64
        );
    }
    s
}

pub fn rig(o: Opts) -> Rig {
    let fake = |i: usize, connect: Option<SocketAddr>| {
        FakeAutopilot::spawn_signed(
            FakeConfig {
                system_id: i as u8 + 1,
                min_setpoints: o.min_setpoints,
                offboard_window_ms: o.offboard_window_ms,
                silent: o.leader_silent && i == 0,
                heartbeat_hz: o.heartbeat_hz,
                drop_heartbeat: o.drop_heartbeat,
                ack_arm_only: o.ack_arm_only,
                connect,
                first_frame_ms: o.first_frame_ms,
                unanswered_offboard: o.unanswered_offboard,
                reject_offboard: o.reject_offboard,
                deny_offboard: o.deny_offboard[i],
                ..FakeConfig::default()
            },
            o.fake_signing,
        )
        .expect("fake autopilot")
    };
    // A udpout vehicle's fake listens: it exists before the bridge.
    let mut ap: [Option<FakeAutopilot>; 2] = [0, 1].map(|i| (!o.udpin[i]).then(|| fake(i, None)));
    let mut adapter = [0, 1].map(|_| FakeAdapter::bind("127.0.0.1:0".parse().unwrap(), 2).unwrap());
    let addrs = [0, 1].map(|i| ap[i].as_ref().map(|a| a.addr));
    let text = config_text(&o, addrs, &adapter);
    let cfg = BridgeConfig::from_toml(&text, "test.toml").expect("config");
    let params = Params::paper();
    let bridge = MavlinkBackend::new(cfg.clone(), &params).expect("bridge");
    // A udpin vehicle's fake sends to the port the bridge bound.
    for (i, a) in ap.iter_mut().enumerate() {
        if a.is_none() {
            *a = Some(fake(i, Some(bridge.local_addrs(Role::ALL[i]).mavlink)));
        }
    }
    let ap = ap.map(|a| a.expect("spawned"));
    for (i, a) in adapter.iter_mut().enumerate() {
        let addrs = bridge.local_addrs(Role::ALL[i]);
        a.start(addrs.arm, addrs.wrench, 200.0).unwrap();
    }
    Rig {
        bridge,
        ap,
        adapter,
        cfg,
        params,
    }
}

pub fn command(role: Role, seq: u64, u: [f64; 4], tau: [f64; 2]) -> CommandV1 {
    let mut c = CommandV1 {
        seq,
        state_seq: seq,
        role: role as u32,
        n_joints: 2,
        u,
        ..CommandV1::ZERO
    };
    c.tau[..2].copy_from_slice(&tau);
    c
}

pub const U_LEADER: [f64; 4] = [20.0, 2.0, -1.0, 0.1];
pub const TAU_LEADER: [f64; 2] = [0.3, -0.2];
pub const U_FOLLOWER: [f64; 4] = [25.0, -1.0, 0.5, -0.2];

/// Runs the loop at 1 kHz for `dur`, leader commands from `leader` (None: missing).
pub fn run_loop(
    r: &mut Rig,
    dur: Duration,
    seq: &mut u64,
    mut leader: impl FnMut(u64) -> bool,
    mut on_state: impl FnMut(&[StateV2; 2]),
) {
    let t0 = Instant::now();
    while t0.elapsed() < dur {
        let states = r.bridge.do_begin_tick();
        on_state(&states);
        *seq += 1;
        let l = command(Role::Leader, *seq, U_LEADER, TAU_LEADER);
        let f = command(Role::Follower, *seq, U_FOLLOWER, [0.0, 0.0]);
        let lo = if leader(*seq) { Some(&l) } else { None };
        r.bridge.do_end_tick([lo, Some(&f)]);
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Waits (bounded) until the bridge's view of UAM `role` shows armed in PX4 OFFBOARD.
pub fn wait_armed_offboard(r: &Rig, role: Role, within: Duration) -> bool {
    let t0 = Instant::now();
    while t0.elapsed() < within {
        let t = r.bridge.shared(role).telem();
        if t.armed() && t.custom_mode == 6 << 16 {
            return true;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    false
}
