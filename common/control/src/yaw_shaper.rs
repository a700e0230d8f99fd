//! The leader's yaw reference within the yaw torque a turn may ask of it. Turning the pair
//! drags the follower's admittance (a damper of 1/beta, eq. 21) around the object's lever
//! `L`: at a yaw rate `w` that is a moment `L^2 w / beta` on the leader, against the rotors'
//! drag torque, the smallest authority a quadrotor has. So the shaped yaw rate is held within
//! `w_max = ref_max_yaw_torque beta / L^2` (scheduled on the object the leader carries) and
//! its acceleration within `ref_max_yaw_acc`: a turn within both passes unchanged, a faster
//! one or a long beam turns slower instead of saturating the mixer.
//!
//! The shaped yaw follows the reference's own rate and acceleration (the acceleration by
//! differencing the rate: a reference carries none) plus the position shaper's closing rate
//! toward it (`shaper::closing`).

use crate::reference::Reference;
use crate::shaper::{closing, SPEED_GAIN};
use crate::wrap;
use uam_model::params::{ObjectModel, Params};

#[derive(Debug, Clone)]
pub struct YawShaper {
    max_rate: f64,
    max_acc: f64,
    dt: f64,
    /// Shaped yaw and rate at this period, and the reference's rate a period ago.
    at: Option<(f64, f64, f64)>,
}

impl YawShaper {
    /// Off (the reference as it comes) without an object, or with either limit at 0.
    pub fn new(p: &Params) -> YawShaper {
        let c = &p.control;
        let lever = p.object.length;
        let on = p.object.model != ObjectModel::None
            && c.ref_max_yaw_torque > 0.0
            && c.ref_max_yaw_acc > 0.0
            && c.beta > 0.0
            && lever > 0.0;
        YawShaper {
            max_rate: if on {
                c.ref_max_yaw_torque * c.beta / (lever * lever)
            } else {
                f64::INFINITY
            },
            max_acc: if on { c.ref_max_yaw_acc } else { f64::INFINITY },
            dt: p.control_period_s(),
            at: None,
        }
    }

    /// The largest yaw rate it lets through, rad/s (infinite when off).
    pub fn max_rate(&self) -> f64 {
        self.max_rate
    }

    /// `r` with this period's shaped yaw and yaw rate. It starts on the reference (a run
    /// starts on its reference's heading; a constant heading passes exactly).
    pub fn shape(&mut self, r: &Reference) -> Reference {
        if !self.max_rate.is_finite() {
            return *r;
        }
        let (psi, w, last_rate) = *self.at.get_or_insert((r.yaw, r.yaw_rate, r.yaw_rate));
        let (wm, am) = (self.max_rate, self.max_acc);
        let want = r.yaw_rate + closing(wrap(r.yaw - psi), wm, am);
        let goal = want.clamp(-wm, wm);
        // The reference's own acceleration only while its rate is one the shaper follows.
        let feed = if want.abs() < wm {
            (r.yaw_rate - last_rate) / self.dt
        } else {
            0.0
        };
        let a = (feed + SPEED_GAIN * (goal - w)).clamp(-am, am);
        let now = Reference {
            yaw: psi,
            yaw_rate: w,
            ..*r
        };
        // Constant acceleration over the period: exact for a turn it passes through.
        let next = psi + w * self.dt + 0.5 * a * self.dt * self.dt;
        self.at = Some((next, (w + a * self.dt).clamp(-wm, wm), r.yaw_rate));
        now
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn shaper(length: f64) -> YawShaper {
        let mut p = Params::paper();
        p.object.length = length;
        p.control.ref_max_yaw_torque = 0.1;
        p.control.ref_max_yaw_acc = 0.2;
        YawShaper::new(&p)
    }

    fn turn(t: f64, yaw: f64, ramp: f64) -> Reference {
        let tau = (t / ramp).clamp(0.0, 1.0);
        Reference {
            position: Vector3::zeros(),
            velocity: Vector3::zeros(),
            acceleration: Vector3::zeros(),
            yaw: yaw * tau * tau * (3.0 - 2.0 * tau),
            yaw_rate: yaw * 6.0 * tau * (1.0 - tau) / ramp,
        }
    }

    /// A turn within the rate passes through (45 deg in 12 s, 0.098 rad/s at most, on the
    /// Table 1 beam: 0.1 rad/s); on a 1.5 m beam the rate stays within 0.1 / 1.5^2 = 0.044
    /// rad/s and the turn still arrives, later.
    #[test]
    fn a_turn_within_the_limits_passes_and_a_long_lever_turns_slower() {
        let (yaw, ramp) = (std::f64::consts::FRAC_PI_4, 12.0);
        let mut short = shaper(1.0);
        let mut long = shaper(1.5);
        assert!((long.max_rate() - 0.1 / 2.25).abs() < 1e-12);
        let (mut worst, mut fastest, mut arrived) = (0.0f64, 0.0f64, None);
        for k in 0..40_000 {
            let t = k as f64 * 1e-3;
            let r = turn(t, yaw, ramp);
            let s = short.shape(&r);
            worst = worst.max((s.yaw - r.yaw).abs());
            let l = long.shape(&r);
            fastest = fastest.max(l.yaw_rate.abs());
            if arrived.is_none() && (yaw - l.yaw).abs() < 1e-3 {
                arrived = Some(t);
            }
        }
        // The differenced acceleration lags a period: a few microradians.
        assert!(worst < 1e-5, "the feasible turn moved by {worst} rad");
        assert!(fastest <= long.max_rate() + 1e-12, "{fastest}");
        let t = arrived.expect("the long beam's turn arrives");
        assert!(t > ramp && t < 25.0, "{t}");
    }

    /// Without an object there is no lever to schedule on: the reference as it comes.
    #[test]
    fn without_an_object_it_is_off() {
        let mut p = Params::paper();
        p.object.model = ObjectModel::None;
        let mut s = YawShaper::new(&p);
        let r = turn(3.0, 1.0, 4.0);
        assert_eq!(s.shape(&r).yaw, r.yaw);
    }
}
