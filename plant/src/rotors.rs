//! The rotors' speed dynamics (`[actuators]`, docs/MODEL.md "Rotor dynamics"): each rotor
//! follows the speed its ESC commands through a first-order lag, with one time constant
//! speeding up and another slowing down. The ESC takes the mixer's speed at its own rate,
//! clamped to the speed limits and quantised, and holds it between updates.
//!
//! Integration: the lag is linear and does not depend on the rigid body, and the ESC's
//! command only changes at a sub-step's start, so within a sub-step the speed is known in
//! closed form, `w(t) = c + (w0 - c) exp(-t / tau)`, and it approaches `c` without crossing
//! it (one time constant holds over the whole sub-step). The rotor states are therefore
//! advanced exactly, and the rigid body's RK4 gets the thrust and torques of those exact
//! speeds at each of its stage times (start, middle, end), which keeps the coupled step
//! fourth order; the rotor speeds are not added to the RK4 state, whose layout the model's
//! tangent coordinates and every consumer share.

use uam_model::mixer::Mixer;
use uam_model::params::{ActuatorParams, Params};
use uam_model::VecU;

/// Both UAMs' rotors: their speeds (plant states) and their ESCs' held commands.
#[derive(Debug, Clone)]
pub struct Rotors {
    p: ActuatorParams,
    max_speed: f64,
    mixer: Mixer,
    /// Rotor speeds now, rad/s.
    pub speed: [[f64; 4]; 2],
    /// The speed each ESC drives its motor towards (its last command, clamped, quantised).
    target: [[f64; 4]; 2],
    /// The ESC update slot last taken; `None` before the first.
    slot: Option<u64>,
}

impl Rotors {
    /// The rotors at the speeds `start` (the hover trim), or `None` with ideal actuators
    /// (the plant then applies the mixer's inputs directly, as without this model).
    pub fn new(params: &Params, start: [[f64; 4]; 2]) -> Option<Rotors> {
        if params.actuators.is_ideal() {
            return None;
        }
        let u = &params.uav;
        Some(Rotors {
            p: params.actuators.clone(),
            max_speed: u.max_rotor_speed,
            mixer: Mixer::new(u.thrust_coeff, u.drag_coeff, u.max_rotor_speed),
            speed: start,
            target: start,
            slot: None,
        })
    }

    /// One commanded speed as the ESC produces it: within the limits, on its steps.
    fn esc_command(&self, w: f64) -> f64 {
        let (lo, hi) = (self.p.min_rotor_speed, self.max_speed);
        let w = w.clamp(lo, hi);
        match self.p.quantisation_steps {
            0 => w,
            n => {
                let q = (hi - lo) / n as f64;
                lo + ((w - lo) / q).round() * q
            }
        }
    }

    /// Offers the mixer's speeds at the start of sub-step `index` (counted from the run's
    /// start) of `dt` seconds: the ESC takes them if one of its updates falls due.
    pub fn offer(&mut self, commanded: [[f64; 4]; 2], index: u64, dt: f64) {
        let slot = if self.p.esc_rate_hz > 0.0 {
            // The small offset keeps an update due exactly at a sub-step's start on it.
            (index as f64 * dt * self.p.esc_rate_hz + 1e-9).floor() as u64
        } else {
            index
        };
        if self.slot == Some(slot) {
            return;
        }
        self.slot = Some(slot);
        for (i, w) in commanded.iter().enumerate() {
            for k in 0..4 {
                self.target[i][k] = self.esc_command(w[k]);
            }
        }
    }

    /// Rotor `k` of UAM `i` after `h` seconds from now.
    fn speed_after(&self, i: usize, k: usize, h: f64) -> f64 {
        let (w0, c) = (self.speed[i][k], self.target[i][k]);
        let tau = if c > w0 {
            self.p.time_constant_up_s
        } else {
            self.p.time_constant_down_s
        };
        if tau == 0.0 {
            c
        } else {
            c + (w0 - c) * (-h / tau).exp()
        }
    }

    /// The generalised inputs at `h` seconds from now: thrust and body torques of the rotor
    /// speeds then (eq. 24), the joint torques of `applied`.
    pub fn inputs_after(&self, applied: &[VecU; 2], h: f64) -> [VecU; 2] {
        let mut out = *applied;
        for (i, v) in out.iter_mut().enumerate() {
            let mut w2 = [0.0; 4];
            for (k, x) in w2.iter_mut().enumerate() {
                let w = self.speed_after(i, k, h);
                *x = w * w;
            }
            let u = self.mixer.inputs(w2);
            for k in 0..4 {
                v[k] = u[k];
            }
        }
        out
    }

    /// Moves the rotor states `h` seconds on (the end of a sub-step).
    pub fn advance(&mut self, h: f64) {
        let mut next = self.speed;
        for (i, w) in next.iter_mut().enumerate() {
            for (k, x) in w.iter_mut().enumerate() {
                *x = self.speed_after(i, k, h);
            }
        }
        self.speed = next;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rotors(a: ActuatorParams) -> Rotors {
        let mut p = Params::paper();
        p.actuators = a;
        Rotors::new(&p, [[400.0; 4]; 2]).unwrap()
    }

    #[test]
    fn ideal_keeps_no_state() {
        assert!(Rotors::new(&Params::paper(), [[400.0; 4]; 2]).is_none());
    }

    #[test]
    fn esc_clamps_and_quantises() {
        let mut a = ActuatorParams::realistic();
        a.min_rotor_speed = 100.0;
        a.quantisation_steps = 10;
        let r = rotors(a);
        // Steps of (838 - 100) / 10 = 73.8 rad/s from 100.
        assert_eq!(r.esc_command(50.0), 100.0);
        assert_eq!(r.esc_command(2000.0), 838.0);
        assert!((r.esc_command(400.0) - (100.0 + 4.0 * 73.8)).abs() < 1e-9);
    }

    #[test]
    fn esc_rate_holds_the_command_between_updates() {
        let mut a = ActuatorParams::realistic();
        a.esc_rate_hz = 400.0;
        let mut r = rotors(a);
        let dt = 0.001 / 4.0;
        // Updates every 2.5 ms: sub-steps 0 and 10 take a command, 1..9 do not.
        r.offer([[500.0; 4]; 2], 0, dt);
        for n in 1..10 {
            r.offer([[600.0; 4]; 2], n, dt);
            assert_eq!(r.target[0][0], 500.0, "sub-step {n}");
        }
        r.offer([[600.0; 4]; 2], 10, dt);
        assert_eq!(r.target[0][0], 600.0);
    }
}
