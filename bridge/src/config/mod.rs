//! The bridge's TOML configuration (`--bridge-config FILE`): per UAM the autopilot endpoint and
//! ids, the maxima that normalise the setpoints, the arm adapter's and the wrist sensor's UDP
//! addresses; rates, timeouts and the failsafe action. Unknown keys are errors; every value is
//! checked by [`BridgeConfig::validate`]. docs/BRIDGE.md lists every key.

use std::net::{SocketAddr, ToSocketAddrs};
use std::path::Path;

use serde::{Deserialize, Serialize};

pub use crate::signing::SigningConfig;

mod validate;

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("{0}")]
    Parse(String),
    #[error("{0}")]
    Invalid(String),
}

/// Which autopilot firmware: sets the custom-mode numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Autopilot {
    Px4,
    Ardupilot,
}

/// What the bridge does on failsafe (and at the end of the run).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FailsafeAction {
    /// Stream a level hover-thrust setpoint for `hover_hold_s`, then MAV_CMD_NAV_LAND.
    HoverThenLand,
    /// MAV_CMD_NAV_LAND at once.
    Land,
    /// Switch to the hold (loiter) mode: PX4 AUTO.LOITER, ArduPilot LOITER.
    HoldMode,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BridgeConfig {
    /// Autopilot firmware of both vehicles.
    #[serde(default = "d_autopilot")]
    pub autopilot: Autopilot,
    /// SET_ACTUATOR_CONTROL_TARGET and joint torque frames sent per second, per UAM.
    #[serde(default = "d_setpoint_hz")]
    pub setpoint_hz: f64,
    /// Our HEARTBEAT rate (MAVLink asks for about 1 Hz).
    #[serde(default = "d_heartbeat_hz")]
    pub heartbeat_hz: f64,
    /// ATTITUDE_QUATERNION and LOCAL_POSITION_NED rate requested at start.
    #[serde(default = "d_telemetry_hz")]
    pub telemetry_hz: f64,
    /// Stop after this many seconds (the loop then flags the last state LAST); none: run
    /// until stopped.
    #[serde(default)]
    pub duration_s: Option<f64>,
    /// Periods without a valid command before the failsafe (default: the parameters'
    /// `timing.stale_periods`, as the simulated plant). The failsafe latches (it lands), so on
    /// hardware a few more periods than the simulation's 3 may be wise.
    #[serde(default)]
    pub stale_periods: Option<u32>,
    #[serde(default)]
    pub timeouts: Timeouts,
    #[serde(default)]
    pub bringup: Bringup,
    #[serde(default)]
    pub failsafe: Failsafe,
    /// MAVLink 2 message signing of the autopilot links (none: off).
    #[serde(default)]
    pub signing: Option<SigningConfig>,
    /// Serve only this vehicle ("leader" or "follower"; `--vehicle` overrides): the bridge of
    /// one vehicle's own computer. Only its `[[uam]]` table is needed and read; the other
    /// vehicle's services, sockets and threads never exist. None: both vehicles.
    #[serde(default)]
    pub vehicle: Option<String>,
    /// The leader's and the follower's (with `vehicle`, at least that one's).
    pub uam: Vec<UamConfig>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Timeouts {
    /// No autopilot HEARTBEAT for this long: failsafe. PX4 sends 1 Hz.
    pub heartbeat_ms: u64,
    /// No ATTITUDE_QUATERNION or LOCAL_POSITION_NED for this long: failsafe.
    pub telemetry_ms: u64,
    /// No joint state frame for this long: failsafe.
    pub joints_ms: u64,
    /// No wrench frame for this long: failsafe.
    pub wrench_ms: u64,
    /// The sender thread's own watchdog: no new setpoint from the loop for this long (the loop
    /// itself stalled): failsafe.
    pub watchdog_ms: u64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Bringup {
    /// Wait this long for the autopilot's first HEARTBEAT.
    pub heartbeat_wait_ms: u64,
    /// Wait this long for the first ATTITUDE_QUATERNION, LOCAL_POSITION_NED, joint and wrench
    /// frames.
    pub telemetry_wait_ms: u64,
    /// Wait this long for each COMMAND_ACK.
    pub ack_timeout_ms: u64,
    /// Attempts per command (a missing COMMAND_ACK or MAV_RESULT_TEMPORARILY_REJECTED is tried
    /// again; DENIED, UNSUPPORTED, FAILED are final), within the bring-up's deadline.
    pub retries: u32,
    /// The pause before the second attempt of a command; it doubles with each further attempt,
    /// up to `retry_backoff_max_ms`.
    pub retry_backoff_ms: u64,
    pub retry_backoff_max_ms: u64,
    /// The autopilot's freshness window: setpoints must have been reaching the vehicle for this
    /// long before OFFBOARD is asked for (PX4 refuses it otherwise). Counted from the first
    /// setpoint sent to the vehicle: on a `udpin` link that is when the autopilot's address was
    /// learnt, not when the bridge started.
    pub stream_before_offboard_ms: u64,
    /// Switch to OFFBOARD (PX4) / GUIDED (ArduPilot). false: the operator does it.
    pub set_offboard: bool,
    /// Arm. false: the operator arms.
    pub arm: bool,
    /// How long after the acknowledgement of OFFBOARD / arming the HEARTBEAT may take to show
    /// it (PX4 sends 1 Hz: 2500 covers one lost HEARTBEAT); also how long finish() waits for
    /// the HEARTBEAT after the failsafe action, for the mode at the end.
    pub confirm_ms: u64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Failsafe {
    pub action: FailsafeAction,
    /// Normalised thrust (0..1) of the level hold setpoint of `hover_then_land`.
    pub hover_thrust: f64,
    /// How long the hover-thrust hold is streamed before landing, s.
    pub hover_hold_s: f64,
    /// Also run the failsafe action when the run ends (recommended with real vehicles).
    pub on_finish: bool,
    /// How long finish() waits for the action's COMMAND_ACK, ms.
    pub finish_wait_ms: u64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UamConfig {
    /// "leader" or "follower".
    pub role: String,
    /// `udpout:HOST:PORT` (send to the autopilot, which replies to our port) or
    /// `udpin:ADDR:PORT` (bind and reply to whoever sent last, e.g. PX4 SITL's 14540).
    pub mavlink: String,
    /// The autopilot's system and component id.
    pub system_id: u8,
    #[serde(default = "d_one")]
    pub component_id: u8,
    /// Our own ids (default: the vehicle's system id, MAV_COMP_ID_ONBOARD_COMPUTER).
    #[serde(default)]
    pub own_system_id: Option<u8>,
    #[serde(default = "d_own_comp")]
    pub own_component_id: u8,
    /// Thrust (N) at throttle 1, and the body torques (N m) at +-1 of roll, pitch, yaw.
    pub max_thrust_n: f64,
    pub max_roll_torque_nm: f64,
    pub max_pitch_torque_nm: f64,
    pub max_yaw_torque_nm: f64,
    /// Where the autopilot's local NED origin is in the uam world (ENU, z up), m.
    #[serde(default)]
    pub origin_enu_m: [f64; 3],
    pub arm: ArmConfig,
    pub wrench: WrenchConfig,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmConfig {
    /// We bind this and receive joint state frames (UAMJ) on it.
    pub listen: String,
    /// We send joint torque frames (UAMT) here.
    pub send_to: String,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WrenchConfig {
    /// We bind this and receive wrench frames (UAMW) on it.
    pub listen: String,
    /// Rotation from the sensor frame to the gripper frame (the arm's last link frame), ZYX
    /// Euler angles roll, pitch, yaw in degrees.
    #[serde(default)]
    pub sensor_rpy_deg: [f64; 3],
    /// The sensor reports what the gripper exerts on the object: flip it.
    #[serde(default)]
    pub negate: bool,
}

fn d_autopilot() -> Autopilot {
    Autopilot::Px4
}
fn d_setpoint_hz() -> f64 {
    250.0
}
fn d_heartbeat_hz() -> f64 {
    2.0
}
fn d_telemetry_hz() -> f64 {
    250.0
}
fn d_one() -> u8 {
    1
}
fn d_own_comp() -> u8 {
    191
}

impl Default for Timeouts {
    fn default() -> Self {
        Timeouts {
            heartbeat_ms: 2500,
            telemetry_ms: 500,
            joints_ms: 500,
            wrench_ms: 500,
            watchdog_ms: 200,
        }
    }
}

impl Default for Bringup {
    fn default() -> Self {
        Bringup {
            heartbeat_wait_ms: 5000,
            telemetry_wait_ms: 3000,
            ack_timeout_ms: 500,
            retries: 5,
            retry_backoff_ms: 100,
            retry_backoff_max_ms: 1000,
            stream_before_offboard_ms: 1000,
            set_offboard: true,
            arm: true,
            confirm_ms: 2500,
        }
    }
}

impl Default for Failsafe {
    fn default() -> Self {
        Failsafe {
            action: FailsafeAction::HoverThenLand,
            hover_thrust: 0.5,
            hover_hold_s: 1.0,
            on_finish: true,
            finish_wait_ms: 2000,
        }
    }
}

/// Resolves `HOST:PORT` to one socket address.
pub fn resolve(addr: &str) -> Result<SocketAddr, String> {
    addr.to_socket_addrs()
        .map_err(|e| format!("{addr}: {e}"))?
        .next()
        .ok_or_else(|| format!("{addr}: no address"))
}

/// A parsed `udpin:` / `udpout:` endpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endpoint {
    /// Bind here; reply to the last sender.
    In(SocketAddr),
    /// Bind an ephemeral port; send here.
    Out(SocketAddr),
}

impl Endpoint {
    pub fn parse(s: &str) -> Result<Endpoint, String> {
        if let Some(a) = s.strip_prefix("udpin:") {
            Ok(Endpoint::In(resolve(a)?))
        } else if let Some(a) = s.strip_prefix("udpout:") {
            Ok(Endpoint::Out(resolve(a)?))
        } else {
            Err(format!("{s}: expected udpin:ADDR:PORT or udpout:HOST:PORT"))
        }
    }
}

impl BridgeConfig {
    pub fn from_toml(text: &str, origin: &str) -> Result<BridgeConfig, ConfigError> {
        BridgeConfig::parse(text, origin, None)
    }

    /// `dir`: where a relative `signing.key_file` is (the config file's folder).
    fn parse(text: &str, origin: &str, dir: Option<&Path>) -> Result<BridgeConfig, ConfigError> {
        let mut c: BridgeConfig = toml::from_str(text).map_err(|e| {
            // toml's messages span lines; keep one line.
            let msg = e.message().replace('\n', " ");
            match e.span() {
                Some(s) => {
                    let line = text[..s.start.min(text.len())].matches('\n').count() + 1;
                    ConfigError::Parse(format!("{origin}: line {line}: {msg}"))
                }
                None => ConfigError::Parse(format!("{origin}: {msg}")),
            }
        })?;
        if let (Some(d), Some(f)) = (dir, c.signing.as_mut().and_then(|s| s.key_file.as_mut())) {
            if f.is_relative() {
                *f = d.join(&*f);
            }
        }
        c.validate()
            .map_err(|e| ConfigError::Invalid(format!("{origin}: {e}")))?;
        Ok(c)
    }

    pub fn load(path: &Path) -> Result<BridgeConfig, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.display().to_string(),
            source,
        })?;
        BridgeConfig::parse(&text, &path.display().to_string(), path.parent())
    }

    /// The tables of the vehicles served, in role order (leader, follower): both, or with
    /// `vehicle` only that one; call after `validate`.
    pub fn served(&self) -> [Option<&UamConfig>; 2] {
        let find = |r: &str| {
            if self.vehicle.as_deref().is_some_and(|v| v != r) {
                return None;
            }
            self.uam.iter().find(|u| u.role == r)
        };
        [find("leader"), find("follower")]
    }

    /// The two UAMs' tables in role order (leader, follower); call after `validate`.
    pub fn by_role(&self) -> [&UamConfig; 2] {
        let find = |r: &str| {
            self.uam
                .iter()
                .find(|u| u.role == r)
                .unwrap_or(&self.uam[0])
        };
        [find("leader"), find("follower")]
    }
}

#[cfg(test)]
mod tests;
