//! The carried beam: its stiffness (errata 9), its grasps, and the wrenches it exerts.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use super::{Mat6, Vec6};
use crate::params::ObjectParams;

/// Cross-section and material constants of the beam.
#[derive(Debug, Clone, Copy)]
pub struct Section {
    pub e: f64,
    pub g: f64,
    pub area: f64,
    /// Second moment of area (square section, both bending axes), m^4.
    pub i: f64,
    /// Torsion constant of a square section, 0.1406 a^4, m^4.
    pub j: f64,
}

impl Section {
    pub fn new(p: &ObjectParams) -> Section {
        let a = p.section;
        Section {
            e: p.youngs_modulus,
            g: p.youngs_modulus / (2.0 * (1.0 + p.poisson_ratio)),
            area: a * a,
            i: a.powi(4) / 12.0,
            j: 0.1406 * a.powi(4),
        }
    }
}

/// Tip stiffness of a cantilever of length `len` along `dir` (+1: +y, -1: -y of the beam
/// frame), clamped at its root: rows/columns (x, y, z, rx, ry, rz), beam axis y.
///
/// Fixes errata 9: bending terms are 12EI/L^3, 6EI/L^2 and 4EI/L (the paper's E/L^2 prefactor
/// gives 4EI/L^2), torsion is GJ/L, and the two bending couplings have opposite signs (a tip
/// moving +x along +y turns about -z; one moving +z turns about +x). Positive-definite for
/// every length.
pub fn cantilever_stiffness(s: &Section, len: f64, dir: f64) -> Mat6 {
    let (e, i) = (s.e, s.i);
    let bend = 12.0 * e * i / len.powi(3);
    let couple = 6.0 * e * i / (len * len) * dir;
    let rot = 4.0 * e * i / len;
    let mut k = Mat6::zeros();
    k[(0, 0)] = bend;
    k[(1, 1)] = e * s.area / len;
    k[(2, 2)] = bend;
    k[(3, 3)] = rot;
    k[(4, 4)] = s.g * s.j / len;
    k[(5, 5)] = rot;
    // x with rz: slope dx/dy = -theta_z, so the coupling is +6EI/L^2 (along +y).
    k[(0, 5)] = couple;
    k[(5, 0)] = couple;
    // z with rx: slope dz/dy = +theta_x, so the coupling is -6EI/L^2 (along +y).
    k[(2, 3)] = -couple;
    k[(3, 2)] = -couple;
    k
}

/// Springs in series: (K1^-1 + K2^-1)^-1.
pub fn series(k1: &Mat6, k2: &Mat6) -> Mat6 {
    let inv1 = k1.try_inverse().expect("stiffness is positive-definite");
    let inv2 = k2.try_inverse().expect("stiffness is positive-definite");
    (inv1 + inv2)
        .try_inverse()
        .expect("stiffness is positive-definite")
}

/// A 6x6 spring-damper between two frames, in a frame `rot` (columns: the spring's axes in the
/// world). Deflection is measured from the rest pose: `dp = p_b - p_a` (world) and `dtheta` the
/// rotation vector taking `a`'s ideal partner orientation to `b`'s.
#[derive(Debug, Clone, Copy)]
pub struct Spring6 {
    pub k: Mat6,
    pub c: Vec6,
}

/// Result of one spring evaluation: wrench on side `a` at its point (world) and on side `b` at
/// its point (world). The two are equal and opposite once moved to a common point, so the
/// spring conserves linear and angular momentum exactly.
#[derive(Debug, Clone, Copy)]
pub struct SpringWrench {
    pub on_a: Vec6,
    pub on_b: Vec6,
}

impl Spring6 {
    /// `a` and `b`: point, orientation, point velocity (world), angular velocity (world).
    /// `rest_ab`: rest orientation of `b` relative to `a`; `frame`: spring axes in the world.
    #[allow(clippy::too_many_arguments)]
    pub fn wrench(
        &self,
        pa: &Vector3<f64>,
        ra: &UnitQuaternion<f64>,
        va: &Vector3<f64>,
        wa: &Vector3<f64>,
        pb: &Vector3<f64>,
        rb: &UnitQuaternion<f64>,
        vb: &Vector3<f64>,
        wb: &Vector3<f64>,
        rest_ab: &UnitQuaternion<f64>,
        rest_offset_a: &Vector3<f64>,
        frame: &Matrix3<f64>,
    ) -> SpringWrench {
        let ideal_b = ra * rest_ab;
        let ideal_pb = pa + ra * rest_offset_a;
        let dp = pb - ideal_pb;
        let dth = (rb * ideal_b.inverse()).scaled_axis();
        let arm = pb - pa;
        let dv = vb - (va + wa.cross(&arm));
        let dw = wb - wa;
        let ft = frame.transpose();
        let (dp_s, dth_s, dv_s, dw_s) = (ft * dp, ft * dth, ft * dv, ft * dw);
        let defl = Vec6::new(dp_s.x, dp_s.y, dp_s.z, dth_s.x, dth_s.y, dth_s.z);
        let rate = Vec6::new(dv_s.x, dv_s.y, dv_s.z, dw_s.x, dw_s.y, dw_s.z);
        // The spring pulls `a` toward `b`'s displacement: +K deflection on a.
        let w_s = self.k * defl + self.c.component_mul(&rate);
        let f = frame * Vector3::new(w_s[0], w_s[1], w_s[2]);
        let t = frame * Vector3::new(w_s[3], w_s[4], w_s[5]);
        // On b at pb: -f, and the torque that balances a's about a common point.
        let tb = -t - (pa - pb).cross(&f);
        SpringWrench {
            on_a: Vec6::new(f.x, f.y, f.z, t.x, t.y, t.z),
            on_b: Vec6::new(-f.x, -f.y, -f.z, tb.x, tb.y, tb.z),
        }
    }
}

/// Principal inertia of the beam about its centre of mass, beam frame (long axis y).
pub fn beam_inertia(p: &ObjectParams) -> Matrix3<f64> {
    let (m, l, a) = (p.mass, p.length, p.section);
    let across = m * (l * l + a * a) / 12.0;
    let along = m * (a * a + a * a) / 12.0;
    Matrix3::from_diagonal(&Vector3::new(across, along, across))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Params;

    #[test]
    fn beam_stiffness_is_symmetric_positive_definite() {
        let p = Params::paper().object;
        let s = Section::new(&p);
        for len in [0.25, 0.5, 1.0, 2.0, 5.0] {
            for dir in [1.0, -1.0] {
                let k = cantilever_stiffness(&s, len, dir);
                assert!((k - k.transpose()).norm() < 1e-9 * k.norm());
                assert!(k.cholesky().is_some(), "not PD at L = {len}");
            }
        }
        // Dimensions: axial EA/L, tip bending 12EI/L^3 at L = 1 m.
        let k = cantilever_stiffness(&s, 1.0, 1.0);
        assert!((k[(1, 1)] - 1e10 * 4e-4).abs() < 1e-3);
        assert!((k[(0, 0)] - 12.0 * 1e10 * 1.6e-7 / 12.0).abs() < 1e-6);
        // Opposite bending couplings.
        assert!(k[(0, 5)] * k[(2, 3)] < 0.0);
    }

    #[test]
    fn cantilever_matches_tip_load_deflection() {
        // Tip force P along x: deflection P L^3 / (3 E I), slope about z of -P L^2 / (2 E I).
        let s = Section::new(&Params::paper().object);
        let l = 0.5;
        let k = cantilever_stiffness(&s, l, 1.0);
        let f = Vec6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        let d = k.cholesky().unwrap().solve(&f);
        let ei = s.e * s.i;
        assert!((d[0] - l.powi(3) / (3.0 * ei)).abs() < 1e-9 * d[0].abs());
        assert!((d[5] + l * l / (2.0 * ei)).abs() < 1e-9 * d[5].abs());
    }
}
