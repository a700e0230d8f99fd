//! [`BridgeConfig::validate`]: every value checked, each error one line naming the key.

use super::{resolve, BridgeConfig, Endpoint, UamConfig};

fn pos(name: &str, v: f64) -> Result<(), String> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(format!("{name} must be a positive number (got {v})"))
    }
}

impl BridgeConfig {
    /// Rates, timeouts, bring-up, failsafe, signing, then the vehicles' tables.
    pub fn validate(&self) -> Result<(), String> {
        self.validate_rates()?;
        self.validate_timeouts()?;
        self.validate_failsafe()?;
        if let Some(sc) = &self.signing {
            sc.load_key()?;
        }
        self.validate_vehicles()
    }

    fn validate_rates(&self) -> Result<(), String> {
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
        Ok(())
    }

    /// The timeouts and the bring-up's waits and retries.
    fn validate_timeouts(&self) -> Result<(), String> {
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
        Ok(())
    }

    fn validate_failsafe(&self) -> Result<(), String> {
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
        Ok(())
    }

    /// `vehicle`, and one `[[uam]]` table per role served (two without `vehicle`).
    fn validate_vehicles(&self) -> Result<(), String> {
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
            validate_uam(u)?;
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
}

/// One vehicle's table: its addresses resolve, its ids and maxima are sane.
fn validate_uam(u: &UamConfig) -> Result<(), String> {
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
    Ok(())
}
