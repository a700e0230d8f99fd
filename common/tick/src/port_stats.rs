//! What a plant counts per UAM at its command port.

use uam_msg::RejectCounts;

/// Per-UAM bookkeeping of the command port.
#[derive(Debug, Clone, Copy, Default)]
pub struct PortStats {
    /// Commands applied.
    pub accepted: u64,
    /// Commands rejected by validation, by reason.
    pub rejected: RejectCounts,
    /// Periods with no fresh command.
    pub missing: u64,
    /// Times the UAM entered failsafe, and periods spent in it.
    pub failsafe_entries: u64,
    pub failsafe_periods: u64,
    /// Periods in which the mixer limited the command.
    pub saturated_periods: u64,
}
