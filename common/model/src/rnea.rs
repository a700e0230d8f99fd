//! Floating-base Recursive Newton-Euler (paper Sec. II.A, eqs. 5-9, 11-12).
//!
//! Forward recursion from the UAV's velocity and acceleration (gravity entered as an upward
//! base acceleration, eq. 9), backward recursion from the gripper to the base; the result is
//! the generalised force `M nudot + h` for `nu = [v_E, omega_B, qdot]`, with the base rows as
//! [force, world frame; torque, body frame]. All vectors in the world frame; call
//! [`kinematics`](super::kinematics) first.

use nalgebra::Vector3;

use super::{UamData, UamModel, Vec6, VecV, G};

/// Inverse dynamics `tau = M(x) nudot + h(x, nu)` (gravity included).
pub fn rnea(model: &UamModel, data: &mut UamData, nu: &VecV, nudot: &VecV) -> VecV {
    let r = data.rotation;
    let omega_b = Vector3::new(nu[3], nu[4], nu[5]);
    let omega0 = r * omega_b;
    let alpha0 = r * Vector3::new(nudot[3], nudot[4], nudot[5]);
    // eq. (9): the base point's acceleration with gravity as an upward acceleration.
    let acc0 = Vector3::new(nudot[0], nudot[1], nudot[2] + G);

    // Forward recursion.
    let (mut w_prev, mut a_prev, mut acc_prev, mut o_prev) = (omega0, alpha0, acc0, data.position);
    for k in 0..model.n {
        let z = data.joint_axis[k];
        let o = data.joint_origin[k];
        let (qd, qdd) = (nu[6 + k], nudot[6 + k]);
        let d = o - o_prev;
        let acc_o = acc_prev + a_prev.cross(&d) + w_prev.cross(&w_prev.cross(&d));
        let w = w_prev + z * qd;
        let a = a_prev + z * qdd + w_prev.cross(&(z * qd));
        let c = data.link_com[k] - o;
        data.omega[k] = w;
        data.alpha[k] = a;
        data.acc_origin[k] = acc_o;
        data.acc_com[k] = acc_o + a.cross(&c) + w.cross(&w.cross(&c));
        (w_prev, a_prev, acc_prev, o_prev) = (w, a, acc_o, o);
    }

    // Backward recursion: force and moment (about the joint origin) that the parent applies.
    let mut tau = VecV::zeros();
    let (mut f_next, mut n_next, mut o_next) =
        (Vector3::zeros(), Vector3::zeros(), Vector3::zeros());
    for k in (0..model.n).rev() {
        let link = &model.links[k];
        let o = data.joint_origin[k];
        let c = data.link_com[k] - o;
        let inertia = data.link_inertia[k];
        let (w, a) = (data.omega[k], data.alpha[k]);
        let m_acc = data.acc_com[k] * link.mass;
        let f = m_acc + f_next;
        let n = inertia * a
            + w.cross(&(inertia * w))
            + c.cross(&m_acc)
            + n_next
            + (o_next - o).cross(&f_next);
        data.force[k] = f;
        data.moment[k] = n;
        tau[6 + k] = data.joint_axis[k].dot(&n);
        (f_next, n_next, o_next) = (f, n, o);
    }

    // The base: the UAV's own Newton-Euler plus the arm's reaction at joint 1 (eqs. 11-13).
    let (f1, n1) = if model.n > 0 {
        (
            data.force[0],
            data.moment[0] + (data.joint_origin[0] - data.position).cross(&data.force[0]),
        )
    } else {
        (Vector3::zeros(), Vector3::zeros())
    };
    let reaction_torque_b = r.transpose() * n1;
    data.base_reaction = Vec6::new(
        f1.x,
        f1.y,
        f1.z,
        reaction_torque_b.x,
        reaction_torque_b.y,
        reaction_torque_b.z,
    );
    let force = acc0 * model.uav_mass + f1;
    let ib = model.uav_inertia;
    let torque = ib * Vector3::new(nudot[3], nudot[4], nudot[5])
        + omega_b.cross(&(ib * omega_b))
        + reaction_torque_b;
    tau.fixed_rows_mut::<3>(0).copy_from(&force);
    tau.fixed_rows_mut::<3>(3).copy_from(&torque);
    tau
}

/// The bias `h(x, nu)`: Coriolis, centrifugal and gravity (RNE at zero acceleration).
pub fn bias(model: &UamModel, data: &mut UamData, nu: &VecV) -> VecV {
    rnea(model, data, nu, &VecV::zeros())
}

/// The gravity vector alone (RNE at zero velocity and acceleration).
pub fn gravity(model: &UamModel, data: &mut UamData) -> VecV {
    rnea(model, data, &VecV::zeros(), &VecV::zeros())
}
