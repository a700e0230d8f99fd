//! The one validation of a command where no transport loop screens it.

use uam_msg::{CommandV1, Role};

use crate::PortStats;

/// The one validation of a received command where nothing else screens it (the in-process
/// pipeline; the plant loop screens as it drains its ports): checks it against the newest
/// accepted `seq` of its role, counts a rejection in `st`, and passes a valid command on.
pub fn screen<'c>(
    c: &'c CommandV1,
    role: Role,
    n_joints: usize,
    accepted: &mut Option<u64>,
    st: &mut PortStats,
) -> Option<&'c CommandV1> {
    match c.validate(role, n_joints, *accepted) {
        Ok(()) => {
            *accepted = Some(c.seq);
            Some(c)
        }
        Err(r) => {
            st.rejected.count(r);
            None
        }
    }
}
