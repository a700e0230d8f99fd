//! Rotor mixing, eq. (24), with saturation in rotor space.
//!
//! When the requested inputs need a rotor speed outside [0, max], the mixer gives up authority
//! in a fixed order (docs/MODEL.md): yaw torque first, then roll/pitch scaled together, then rotors
//! clipped. Thrust is never traded for attitude: losing it is what drops a UAV.

/// The result of mixing one command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mixed {
    /// Rotor speeds, rad/s.
    pub rotor_speed: [f64; 4],
    /// The inputs the rotors actually produce (eq. 24 applied to `rotor_speed`).
    pub u: [f64; 4],
    /// Which limiter acted: yaw reduced, roll/pitch scaled, rotors clipped.
    pub yaw_limited: bool,
    pub tilt_limited: bool,
    pub clipped: bool,
}

impl Mixed {
    pub fn saturated(&self) -> bool {
        self.yaw_limited || self.tilt_limited || self.clipped
    }
}

#[derive(Debug, Clone, Copy)]
pub struct Mixer {
    pub b: f64,
    pub d: f64,
    pub max_speed: f64,
}

impl Mixer {
    pub fn new(b: f64, d: f64, max_speed: f64) -> Mixer {
        Mixer { b, d, max_speed }
    }

    /// Eq. (24): inputs from squared rotor speeds.
    pub fn inputs(&self, w2: [f64; 4]) -> [f64; 4] {
        let (b, d) = (self.b, self.d);
        [
            b * (w2[0] + w2[1] + w2[2] + w2[3]),
            b * (w2[3] - w2[1]),
            b * (w2[0] - w2[2]),
            d * (-w2[0] + w2[1] - w2[2] + w2[3]),
        ]
    }

    /// Inverse of eq. (24): squared rotor speeds for inputs (may be out of range).
    pub fn squared_speeds(&self, u: [f64; 4]) -> [f64; 4] {
        let (b, d) = (self.b, self.d);
        let t = u[0] / (4.0 * b);
        let y = u[3] / (4.0 * d);
        [
            t + u[2] / (2.0 * b) - y,
            t - u[1] / (2.0 * b) + y,
            t - u[2] / (2.0 * b) - y,
            t + u[1] / (2.0 * b) + y,
        ]
    }

    fn feasible(&self, w2: &[f64; 4]) -> bool {
        let max2 = self.max_speed * self.max_speed;
        w2.iter()
            .all(|&x| (-1e-9..=max2 * (1.0 + 1e-12)).contains(&x))
    }

    /// Rotor speeds for the requested inputs, limited in priority order.
    pub fn mix(&self, u: [f64; 4]) -> Mixed {
        let max2 = self.max_speed * self.max_speed;
        let mut out = Mixed {
            rotor_speed: [0.0; 4],
            u,
            yaw_limited: false,
            tilt_limited: false,
            clipped: false,
        };
        let mut cmd = u;
        let mut w2 = self.squared_speeds(cmd);
        if !self.feasible(&w2) {
            // 1. Yaw: each rotor's w2 is linear in U4 with slope +-1/(4d); keep the U4 nearest the
            //    request inside the intersection of all rotors' intervals, if there is one.
            let base = self.squared_speeds([cmd[0], cmd[1], cmd[2], 0.0]);
            let slope = [-1.0, 1.0, -1.0, 1.0].map(|s: f64| s / (4.0 * self.d));
            let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
            for i in 0..4 {
                let a = (0.0 - base[i]) / slope[i];
                let b = (max2 - base[i]) / slope[i];
                lo = lo.max(a.min(b));
                hi = hi.min(a.max(b));
            }
            out.yaw_limited = true;
            cmd[3] = if lo <= hi { cmd[3].clamp(lo, hi) } else { 0.0 };
            w2 = self.squared_speeds(cmd);
            if !self.feasible(&w2) {
                // 2. Roll/pitch: scale (U2, U3) by the largest s in [0, 1] that fits.
                let mid = self.squared_speeds([cmd[0], 0.0, 0.0, cmd[3]]);
                let mut s: f64 = 1.0;
                for i in 0..4 {
                    let delta = w2[i] - mid[i];
                    if delta > 0.0 && w2[i] > max2 {
                        s = s.min(((max2 - mid[i]) / delta).max(0.0));
                    } else if delta < 0.0 && w2[i] < 0.0 {
                        s = s.min((mid[i] / -delta).max(0.0));
                    }
                }
                out.tilt_limited = true;
                cmd[1] *= s;
                cmd[2] *= s;
                w2 = self.squared_speeds(cmd);
                // 3. What is left (thrust itself out of range) is clipped per rotor.
                if !self.feasible(&w2) {
                    out.clipped = true;
                }
            }
        }
        for (i, x) in w2.iter().enumerate() {
            out.rotor_speed[i] = x.clamp(0.0, max2).sqrt();
        }
        out.u = self.inputs(out.rotor_speed.map(|w| w * w));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mixer() -> Mixer {
        Mixer::new(8e-5, 1e-6, 838.0)
    }

    #[test]
    fn round_trip_inside_limits() {
        let m = mixer();
        let u = [15.7, 0.3, -0.2, 0.01];
        let mixed = m.mix(u);
        assert!(!mixed.saturated());
        for i in 0..4 {
            assert!(
                (mixed.u[i] - u[i]).abs() < 1e-9 * (1.0 + u[i].abs()),
                "{i}: {:?}",
                mixed.u
            );
        }
        let w2 = m.squared_speeds(u);
        let back = m.inputs(w2);
        for i in 0..4 {
            assert!((back[i] - u[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn yaw_goes_first_and_thrust_is_kept() {
        let m = mixer();
        let mixed = m.mix([15.7, 0.0, 0.0, 1.0]);
        assert!(mixed.yaw_limited && !mixed.tilt_limited && !mixed.clipped);
        assert!((mixed.u[0] - 15.7).abs() < 1e-9);
        assert!(mixed.u[3] > 0.0 && mixed.u[3] < 1.0);
    }

    #[test]
    fn roll_is_scaled_not_thrust() {
        let m = mixer();
        let mixed = m.mix([15.7, 20.0, 0.0, 0.0]);
        assert!(mixed.tilt_limited && !mixed.clipped);
        assert!((mixed.u[0] - 15.7).abs() < 1e-9);
        assert!(mixed.u[1] > 0.0 && mixed.u[1] < 20.0);
        assert!(mixed.rotor_speed.iter().all(|w| *w >= 0.0 && *w <= 838.0));
    }

    #[test]
    fn impossible_thrust_is_clipped() {
        let m = mixer();
        let mixed = m.mix([1000.0, 0.0, 0.0, 0.0]);
        assert!(mixed.clipped);
        assert!(mixed.rotor_speed.iter().all(|w| (*w - 838.0).abs() < 1e-9));
    }
}
