//! The gripper Jacobian (eq. 16, in one frame: errata 6) and the input matrix B (errata 5).

use nalgebra::Vector3;

use super::{skew, UamData, UamModel};

/// Fills `data.jacobian`: `[v_gripper; omega_gripper]` (world) = J nu. Its transpose maps the
/// wrench on the gripper (world, at the gripper point) to generalised forces. Only the
/// entries that can be non-zero are written: the others stay as `UamData::new` left them,
/// zero (clearing the 6 x 12 matrix on every call was a twentieth of a pair derivative).
pub fn gripper_jacobian(model: &UamModel, data: &mut UamData) {
    let j = &mut data.jacobian;
    let r = data.rotation;
    let pg = data.tool_position;
    for i in 0..3 {
        j[(i, i)] = 1.0;
    }
    // omega_world = R omega_B: v_g gains omega_world x (pg - p) = -skew(pg - p) R omega_B.
    let lin_ang = -skew(&(pg - data.position)) * r;
    j.fixed_view_mut::<3, 3>(0, 3).copy_from(&lin_ang);
    j.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
    for k in 0..model.n {
        let a = data.joint_axis[k];
        let lin: Vector3<f64> = a.cross(&(pg - data.joint_origin[k]));
        for i in 0..3 {
            j[(i, 6 + k)] = lin[i];
            j[(3 + i, 6 + k)] = a[i];
        }
    }
}

/// Fills `data.input`: B of eq. (14), (6+n) x (4+n), corrected (errata 5). Column 1 is the
/// thrust direction `R e3 = [u_x, u_y, c(phi) c(theta)]`; U2, U3 act on the arm length l_a
/// about body x, y; U4 is the body z torque; the joints take their torques directly.
pub fn input_matrix(model: &UamModel, data: &mut UamData) {
    let b = &mut data.input;
    b.fill(0.0);
    let thrust = data.rotation.column(2);
    for i in 0..3 {
        b[(i, 0)] = thrust[i];
    }
    b[(3, 1)] = model.arm_length;
    b[(4, 2)] = model.arm_length;
    b[(5, 3)] = 1.0;
    for k in 0..model.n {
        b[(6 + k, 4 + k)] = 1.0;
    }
}
