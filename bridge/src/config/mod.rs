//! The bridge's TOML configuration (`--bridge-config FILE`): per UAM the autopilot endpoint and
//! ids, the maxima that normalise the setpoints, the arm adapter's and the wrist sensor's UDP
//! addresses; rates, timeouts and the failsafe action. Unknown keys are errors; every value is
//! checked by [`BridgeConfig::validate`]. docs/BRIDGE.md lists every key.

use std::net::{SocketAddr, ToSocketAddrs};
use std::path::Path;

use serde::{Deserialize, Serialize};

pub use crate::signing::SigningConfig;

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

    pub fn validate(&self) -> Result<(), String> {
        let pos = |name: &str, v: f64| -> Result<(), String> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("{name} must be a positive number (got {v})"))
            }
        };
        pos("setpoint_hz", self.setpoint_hz)?;
        pos("heartbeat_hz", self.heartbeat_hz)?;
        pos("telemetry_hz", self.telemetry_hz)?;
        if self.setpoint_hz > 2000.0 || self.telemetry_hz > 2000.0 {
            return Err("setpoint_hz and telemetry_hz must be at most 2000".into());
        }
        if self.setpoint_hz < 5.0 {
            return Err("setpoint_hz must be at least 5 (PX4 drops OFFBOARD below 2 Hz)".into());
        }
        if let Some(n) = self.stale_periods {
            if n == 0 || n > 100_000 {
                return Err(format!("stale_periods must be 1 .. 100000 (got {n})"));
            }
        }
        if let Some(d) = self.duration_s {
            pos("duration_s", d)?;
        }
        let t = &self.timeouts;
        for (n, v) in [
            ("timeouts.heartbeat_ms", t.heartbeat_ms),
            ("timeouts.telemetry_ms", t.telemetry_ms),
            ("timeouts.joints_ms", t.joints_ms),
            ("timeouts.wrench_ms", t.wrench_ms),
            ("timeouts.watchdog_ms", t.watchdog_ms),
            ("bringup.heartbeat_wait_ms", self.bringup.heartbeat_wait_ms),
            ("bringup.telemetry_wait_ms", self.bringup.telemetry_wait_ms),
            ("bringup.ack_timeout_ms", self.bringup.ack_timeout_ms),
            ("bringup.confirm_ms", self.bringup.confirm_ms),
            ("bringup.retry_backoff_ms", self.bringup.retry_backoff_ms),
            (
                "bringup.retry_backoff_max_ms",
                self.bringup.retry_backoff_max_ms,
            ),
        ] {
            if v == 0 || v > 600_000 {
                return Err(format!("{n} must be 1 .. 600000 ms (got {v})"));
            }
        }
        let b = &self.bringup;
        if b.retries == 0 || b.retries > 20 {
            return Err("bringup.retries must be 1 .. 20".into());
        }
        if b.retry_backoff_max_ms < b.retry_backoff_ms {
            return Err(format!(
                "bringup.retry_backoff_max_ms ({}) must be at least retry_backoff_ms ({})",
                b.retry_backoff_max_ms, b.retry_backoff_ms
            ));
        }
        if b.stream_before_offboard_ms > 600_000 {
            return Err(format!(
                "bringup.stream_before_offboard_ms must be 0 .. 600000 ms (got {})",
                b.stream_before_offboard_ms
            ));
        }
        let setpoint_period_ms = 1000.0 / self.setpoint_hz;
        if (t.watchdog_ms as f64) < 2.0 * setpoint_period_ms {
            return Err(format!(
                "timeouts.watchdog_ms ({}) must be at least two setpoint periods ({:.1} ms)",
                t.watchdog_ms,
                2.0 * setpoint_period_ms
            ));
        }
        let f = &self.failsafe;
        if !(f.hover_thrust.is_finite() && (0.0..=1.0).contains(&f.hover_thrust)) {
            return Err(format!(
                "failsafe.hover_thrust must be in 0 .. 1 (got {})",
                f.hover_thrust
            ));
        }
        if !(f.hover_hold_s.is_finite() && (0.0..=30.0).contains(&f.hover_hold_s)) {
            return Err("failsafe.hover_hold_s must be in 0 .. 30".into());
        }
        if let Some(sc) = &self.signing {
            sc.load_key()?;
        }
        let only = match self.vehicle.as_deref() {
            None => None,
            Some("leader") => Some(0),
            Some("follower") => Some(1),
            Some(v) => return Err(format!("vehicle must be leader or follower (got {v:?})")),
        };
        if only.is_none() && self.uam.len() != 2 {
            return Err(format!(
                "exactly two [[uam]] tables are needed (leader, follower), got {}",
                self.uam.len()
            ));
        }
        let mut seen = [false; 2];
        for u in &self.uam {
            let i = match u.role.as_str() {
                "leader" => 0,
                "follower" => 1,
                r => return Err(format!("uam.role must be leader or follower (got {r:?})")),
            };
            if seen[i] {
                return Err(format!("two [[uam]] tables with role {}", u.role));
            }
            seen[i] = true;
            // The other vehicle's table of a one-vehicle bridge is not read (its addresses may
            // not even resolve on this computer).
            if only.is_some_and(|k| k != i) {
                continue;
            }
            let r = &u.role;
            Endpoint::parse(&u.mavlink).map_err(|e| format!("{r}: mavlink: {e}"))?;
            resolve(&u.arm.listen).map_err(|e| format!("{r}: arm.listen: {e}"))?;
            resolve(&u.arm.send_to).map_err(|e| format!("{r}: arm.send_to: {e}"))?;
            resolve(&u.wrench.listen).map_err(|e| format!("{r}: wrench.listen: {e}"))?;
            if u.system_id == 0 {
                return Err(format!("{r}: system_id must be 1 .. 255"));
            }
            for (n, v) in [
                ("max_thrust_n", u.max_thrust_n),
                ("max_roll_torque_nm", u.max_roll_torque_nm),
                ("max_pitch_torque_nm", u.max_pitch_torque_nm),
                ("max_yaw_torque_nm", u.max_yaw_torque_nm),
            ] {
                pos(&format!("{r}: {n}"), v)?;
            }
            if u.origin_enu_m
                .iter()
                .chain(&u.wrench.sensor_rpy_deg)
                .any(|v| !v.is_finite())
            {
                return Err(format!(
                    "{r}: origin_enu_m and sensor_rpy_deg must be finite"
                ));
            }
        }
        if let Some(k) = only {
            if !seen[k] {
                return Err(format!(
                    "vehicle = {:?} but there is no [[uam]] table with that role",
                    self.vehicle.as_deref().unwrap_or("")
                ));
            }
        }
        Ok(())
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
mod tests {
    use super::*;

    pub(crate) const EXAMPLE: &str = r#"
setpoint_hz = 200.0
[timeouts]
heartbeat_ms = 2500
telemetry_ms = 500
joints_ms = 500
wrench_ms = 500
watchdog_ms = 200
[[uam]]
role = "leader"
mavlink = "udpout:127.0.0.1:14540"
system_id = 1
max_thrust_n = 40.0
max_roll_torque_nm = 2.0
max_pitch_torque_nm = 2.0
max_yaw_torque_nm = 0.5
arm = { listen = "127.0.0.1:15600", send_to = "127.0.0.1:15601" }
wrench = { listen = "127.0.0.1:15602" }
[[uam]]
role = "follower"
mavlink = "udpin:127.0.0.1:14541"
system_id = 2
max_thrust_n = 40.0
max_roll_torque_nm = 2.0
max_pitch_torque_nm = 2.0
max_yaw_torque_nm = 0.5
arm = { listen = "127.0.0.1:15610", send_to = "127.0.0.1:15611" }
wrench = { listen = "127.0.0.1:15612", sensor_rpy_deg = [0.0, 0.0, 90.0] }
"#;

    #[test]
    fn example_parses() {
        let c = BridgeConfig::from_toml(EXAMPLE, "x.toml").unwrap();
        assert_eq!(c.setpoint_hz, 200.0);
        assert_eq!(c.by_role()[1].system_id, 2);
        assert_eq!(c.failsafe.action, FailsafeAction::HoverThenLand);
        assert_eq!(
            Endpoint::parse(&c.uam[1].mavlink).unwrap(),
            Endpoint::In("127.0.0.1:14541".parse().unwrap())
        );
    }

    #[test]
    fn errors_are_one_line() {
        let bad = EXAMPLE.replace("setpoint_hz = 200.0", "setpoint_hz = 200.0\nbogus = 1");
        let e = BridgeConfig::from_toml(&bad, "x.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("x.toml: line 3") && e.contains("bogus"), "{e}");
        assert!(!e.contains('\n'), "{e}");
        let bad = EXAMPLE.replace("udpin:127.0.0.1:14541", "tcp:1.2.3.4:5");
        let e = BridgeConfig::from_toml(&bad, "x.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("follower: mavlink"), "{e}");
        let bad = EXAMPLE.replace("role = \"follower\"", "role = \"leader\"");
        let e = BridgeConfig::from_toml(&bad, "x.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("two [[uam]] tables with role leader"), "{e}");
        let bad = EXAMPLE.replace(
            "max_yaw_torque_nm = 0.5\narm",
            "max_yaw_torque_nm = -1.0\narm",
        );
        let e = BridgeConfig::from_toml(&bad, "x.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("max_yaw_torque_nm must be a positive"), "{e}");
        let bad = EXAMPLE.replace("watchdog_ms = 200", "watchdog_ms = 5");
        let e = BridgeConfig::from_toml(&bad, "x.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("watchdog_ms"), "{e}");
        let with_bringup =
            |t: &str| EXAMPLE.replace("[timeouts]", &format!("[bringup]\n{t}\n[timeouts]"));
        let e = BridgeConfig::from_toml(
            &with_bringup("retry_backoff_ms = 500\nretry_backoff_max_ms = 100"),
            "x.toml",
        )
        .unwrap_err()
        .to_string();
        assert_eq!(
            e,
            "x.toml: bringup.retry_backoff_max_ms (100) must be at least retry_backoff_ms (500)"
        );
        let e = BridgeConfig::from_toml(&with_bringup("retry_backoff_ms = 0"), "x.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("bringup.retry_backoff_ms must be 1 .. 600000 ms"),
            "{e}"
        );
        let c = BridgeConfig::from_toml(&with_bringup("stream_before_offboard_ms = 600"), "x.toml")
            .unwrap();
        assert_eq!(c.bringup.stream_before_offboard_ms, 600);
        assert_eq!(c.bringup.retries, 5);
    }

    #[test]
    fn signing_key_from_text_or_file_never_shown() {
        let hex = "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff";
        let with = |t: &str| EXAMPLE.replace("[timeouts]", &format!("{t}\n[timeouts]"));
        let c = BridgeConfig::from_toml(&with(&format!("[signing]\nkey = \"{hex}\"")), "x.toml")
            .unwrap();
        let s = c.signing.as_ref().unwrap();
        assert_eq!(s.load_key().unwrap()[1], 0x11);
        assert_eq!(s.link_id, 1);
        assert!(!s.accept_unsigned);
        // Neither Debug nor serialising shows it.
        assert!(!format!("{c:?}").contains("aabbcc"), "{c:?}");
        assert!(!serde_json::to_string(&c).unwrap().contains("aabbcc"));
        // From a file.
        let f = std::env::temp_dir().join(format!("uam-key-{}", std::process::id()));
        std::fs::write(&f, format!("{hex}\n")).unwrap();
        let t = with(&format!(
            "[signing]\nkey_file = \"{}\"\nlink_id = 9",
            f.display()
        ));
        let c = BridgeConfig::from_toml(&t, "x.toml").unwrap();
        assert_eq!(c.signing.as_ref().unwrap().load_key().unwrap()[31], 0xff);
        assert_eq!(c.signing.as_ref().unwrap().link_id, 9);
        // Relative to the config file's folder.
        let dir = std::env::temp_dir().join(format!("uam-keydir-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("mav.key"), hex).unwrap();
        let cf = dir.join("bridge.toml");
        std::fs::write(&cf, with("[signing]\nkey_file = \"mav.key\"")).unwrap();
        let c = BridgeConfig::load(&cf).unwrap();
        assert_eq!(c.signing.unwrap().key_file.unwrap(), dir.join("mav.key"));
        let _ = std::fs::remove_dir_all(&dir);
        let _ = std::fs::remove_file(&f);
        // A bad key is a one-line error that does not repeat it; both or neither is an error.
        let e = BridgeConfig::from_toml(&with("[signing]\nkey = \"hunter2hunter2\""), "x.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("x.toml: signing.key: expected 32 bytes"),
            "{e}"
        );
        assert!(!e.contains("hunter2"), "{e}");
        let e = BridgeConfig::from_toml(
            &with(&format!("[signing]\nkey = \"{hex}\"\nkey_file = \"/k\"")),
            "x.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("exactly one of key and key_file"), "{e}");
    }
}
