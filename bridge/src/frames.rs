//! Frame conventions between uam and the autopilot (MAVROS convention).
//!
//! uam: world frame x, y, z up (treated as ENU: x east, y north, z up); body frame FLU
//! (x forward, y left, z up along thrust). PX4 and ArduPilot: local frame NED (x north, y east,
//! z down) and body frame FRD (x forward, y right, z down).
//!
//! - vectors, world: ENU <-> NED is `(x, y, z) -> (y, x, -z)` (its own inverse);
//! - vectors, body: FLU <-> FRD is `(x, y, z) -> (x, -y, -z)` (its own inverse);
//! - attitude: `q_enu_flu = Q_ENU_NED * q_ned_frd * Q_FRD_FLU`, where `Q_ENU_NED` is the
//!   half-turn about `(1, 1, 0)/sqrt 2` and `Q_FRD_FLU` the half-turn about x. Quaternions are
//!   `(w, x, y, z)`, body-to-world (they rotate body coordinates into world coordinates), as in
//!   `StateV2::quaternion` and MAVLink's `ATTITUDE_QUATERNION` (`q1..q4`).
//!
//! Consequences (tested below): a NED yaw of +90 deg (nose east) is an ENU yaw of 0; in general
//! `yaw_enu = 90 deg - yaw_ned`; roll keeps its value and sign; pitch changes sign (NED pitch
//! up is positive about y right; in ZYX Euler angles about y left nose up is negative).

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use std::f64::consts::FRAC_1_SQRT_2;

/// World vector NED -> ENU (also ENU -> NED).
#[inline]
pub fn ned_to_enu(v: [f64; 3]) -> [f64; 3] {
    [v[1], v[0], -v[2]]
}

/// World vector ENU -> NED.
#[inline]
pub fn enu_to_ned(v: [f64; 3]) -> [f64; 3] {
    [v[1], v[0], -v[2]]
}

/// Body vector FRD -> FLU (also FLU -> FRD).
#[inline]
pub fn frd_to_flu(v: [f64; 3]) -> [f64; 3] {
    [v[0], -v[1], -v[2]]
}

/// Body vector FLU -> FRD.
#[inline]
pub fn flu_to_frd(v: [f64; 3]) -> [f64; 3] {
    [v[0], -v[1], -v[2]]
}

fn q_enu_ned() -> UnitQuaternion<f64> {
    UnitQuaternion::new_unchecked(Quaternion::new(0.0, FRAC_1_SQRT_2, FRAC_1_SQRT_2, 0.0))
}

fn q_frd_flu() -> UnitQuaternion<f64> {
    UnitQuaternion::new_unchecked(Quaternion::new(0.0, 1.0, 0.0, 0.0))
}

fn to_unit(q: [f64; 4]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]))
}

fn to_array(q: &UnitQuaternion<f64>) -> [f64; 4] {
    let c = q.quaternion().coords;
    // Canonical sign (w >= 0): the same rotation always prints the same.
    let s = if c.w < 0.0 { -1.0 } else { 1.0 };
    [s * c.w, s * c.x, s * c.y, s * c.z]
}

/// Attitude FRD-body-to-NED `(w, x, y, z)` -> FLU-body-to-ENU `(w, x, y, z)`, normalised.
pub fn q_ned_frd_to_enu_flu(q: [f64; 4]) -> [f64; 4] {
    to_array(&(q_enu_ned() * to_unit(q) * q_frd_flu()))
}

/// Attitude FLU-body-to-ENU -> FRD-body-to-NED (the inverse of [`q_ned_frd_to_enu_flu`]).
pub fn q_enu_flu_to_ned_frd(q: [f64; 4]) -> [f64; 4] {
    to_array(&(q_enu_ned().inverse() * to_unit(q) * q_frd_flu().inverse()))
}

/// `(w, x, y, z)` of `R = Rz(yaw) Ry(pitch) Rx(roll)`, radians.
pub fn q_from_euler(roll: f64, pitch: f64, yaw: f64) -> [f64; 4] {
    to_array(&UnitQuaternion::from_euler_angles(roll, pitch, yaw))
}

/// ZYX Euler angles `(roll, pitch, yaw)` of a `(w, x, y, z)` quaternion, radians.
pub fn euler_from_q(q: [f64; 4]) -> (f64, f64, f64) {
    to_unit(q).euler_angles()
}

/// Rotates a vector by a `(w, x, y, z)` quaternion.
pub fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let r = to_unit(q) * Vector3::from(v);
    [r.x, r.y, r.z]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < tol)
    }

    /// Same rotation (q and -q are one rotation).
    fn same_rot(a: [f64; 4], b: [f64; 4]) -> bool {
        let d: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        (d.abs() - 1.0).abs() < 1e-12
    }

    #[test]
    fn vector_round_trips() {
        let v = [1.0, -2.0, 3.5];
        assert_eq!(ned_to_enu([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0]);
        assert_eq!(frd_to_flu([1.0, 2.0, 3.0]), [1.0, -2.0, -3.0]);
        assert_eq!(enu_to_ned(ned_to_enu(v)), v);
        assert_eq!(ned_to_enu(enu_to_ned(v)), v);
        assert_eq!(flu_to_frd(frd_to_flu(v)), v);
        assert_eq!(frd_to_flu(flu_to_frd(v)), v);
    }

    #[test]
    fn quaternion_round_trip() {
        for &(r, p, y) in &[
            (0.0, 0.0, 0.0),
            (0.3, -0.2, 1.0),
            (-1.2, 0.7, -2.9),
            (0.05, 1.4, 3.0),
        ] {
            let q = q_from_euler(r, p, y);
            assert!(same_rot(q_enu_flu_to_ned_frd(q_ned_frd_to_enu_flu(q)), q));
            assert!(same_rot(q_ned_frd_to_enu_flu(q_enu_flu_to_ned_frd(q)), q));
        }
    }

    #[test]
    fn attitude_conversion_agrees_with_vector_conversion() {
        // R_enu_flu v_flu must equal ned_to_enu(R_ned_frd flu_to_frd(v_flu)) for any v.
        let q_ned = q_from_euler(0.4, -0.3, 2.2);
        let q_enu = q_ned_frd_to_enu_flu(q_ned);
        for v in [
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.3, -0.7, 2.0],
        ] {
            let a = rotate(q_enu, v);
            let b = ned_to_enu(rotate(q_ned, flu_to_frd(v)));
            assert!(close(&a, &b, 1e-12), "{a:?} vs {b:?}");
        }
    }

    #[test]
    fn level_north_is_enu_yaw_90() {
        let q = q_ned_frd_to_enu_flu([1.0, 0.0, 0.0, 0.0]);
        let (r, p, y) = euler_from_q(q);
        assert!(close(&[r, p, y], &[0.0, 0.0, 90f64.to_radians()], 1e-12));
        // Nose points north = +y in ENU; thrust axis (body z) points up.
        assert!(close(&rotate(q, [1.0, 0.0, 0.0]), &[0.0, 1.0, 0.0], 1e-12));
        assert!(close(&rotate(q, [0.0, 0.0, 1.0]), &[0.0, 0.0, 1.0], 1e-12));
    }

    #[test]
    fn ned_yaw_plus_90_is_enu_yaw_0() {
        let h = 45f64.to_radians();
        let q_ned = [h.cos(), 0.0, 0.0, h.sin()]; // yaw +90 deg about NED down: nose east
        let q = q_ned_frd_to_enu_flu(q_ned);
        assert!(close(&q, &[1.0, 0.0, 0.0, 0.0], 1e-12), "{q:?}");
        let (_, _, y) = euler_from_q(q);
        assert!(y.abs() < 1e-12);
        // And generally yaw_enu = 90 deg - yaw_ned.
        for yaw_ned_deg in [-170.0f64, -45.0, 10.0, 135.0] {
            let q = q_ned_frd_to_enu_flu(q_from_euler(0.0, 0.0, yaw_ned_deg.to_radians()));
            let (_, _, y) = euler_from_q(q);
            let want = (90.0 - yaw_ned_deg).to_radians();
            let d = (y - want + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            assert!(d.abs() < 1e-12, "yaw_ned {yaw_ned_deg}: {y} vs {want}");
        }
    }

    #[test]
    fn roll_keeps_sign_pitch_flips() {
        // NED roll +30 deg (right wing down), heading east so that ENU yaw is 0.
        let q = q_ned_frd_to_enu_flu(q_from_euler(30f64.to_radians(), 0.0, 90f64.to_radians()));
        let (r, p, y) = euler_from_q(q);
        assert!(close(&[r, p, y], &[30f64.to_radians(), 0.0, 0.0], 1e-12));
        // Right wing down = left wing (FLU +y) up.
        assert!(rotate(q, [0.0, 1.0, 0.0])[2] > 0.4);
        // NED pitch +20 deg (nose up) is ZYX pitch -20 deg in ENU/FLU, nose up as well.
        let q = q_ned_frd_to_enu_flu(q_from_euler(0.0, 20f64.to_radians(), 90f64.to_radians()));
        let (r, p, y) = euler_from_q(q);
        assert!(close(&[r, p, y], &[0.0, -20f64.to_radians(), 0.0], 1e-12));
        assert!(rotate(q, [1.0, 0.0, 0.0])[2] > 0.3);
    }

    #[test]
    fn body_rates() {
        // Roll rate keeps its sign; pitch and yaw rates change sign.
        assert_eq!(frd_to_flu([0.1, 0.2, 0.3]), [0.1, -0.2, -0.3]);
    }
}
