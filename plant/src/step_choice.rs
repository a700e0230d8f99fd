//! The physics step a plant integrates at, as the calibration stage ([`crate::step`]) chose
//! it: a plain value the plant is built with, so building one never searches.

use uam_model::integrate::{auto_step, check_step, IntegrateError};
use uam_model::modes::ModeReport;
use uam_model::params::Params;

/// Where a step came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StepSource {
    /// `physics_dt` in seconds, as configured.
    Configured,
    /// Chosen by the accuracy search in this process.
    Searched,
    /// Chosen by an earlier search with the same parameters and executable.
    Cached,
}

/// The resolved physics step.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StepChoice {
    /// The step, s.
    pub dt_s: f64,
    /// Sub-steps per control period.
    pub substeps: u32,
    /// The stability rule's step (half of RK4's limit), s.
    pub stable_dt_s: f64,
    /// RK4's stability limit of the open-loop modes, s, and the fastest mode, Hz.
    pub rk4_limit_s: f64,
    pub fastest_hz: f64,
    /// The window's position error at `dt_s` (Richardson from half the step), m; `None` for a
    /// configured step.
    pub window_error_m: Option<f64>,
    /// Whether `window_error_m * MARGIN <= CONTRACT_M` (false: the finest step tried, or a
    /// closed loop that diverges at any step).
    pub meets_contract: bool,
    pub source: StepSource,
}

impl StepChoice {
    /// A step given in seconds, checked against the RK4 stability limit of `report`'s
    /// open-loop modes.
    pub fn configured(
        p: &Params,
        dt: f64,
        report: &ModeReport,
    ) -> Result<StepChoice, IntegrateError> {
        let period = p.control_period_s();
        let stable = auto_step(period, report.max_rk4_dt);
        check_step(dt, report.max_rk4_dt, report.fastest_hz)?;
        Ok(StepChoice {
            dt_s: dt,
            substeps: p.substeps_for(dt),
            stable_dt_s: stable,
            rk4_limit_s: report.max_rk4_dt,
            fastest_hz: report.fastest_hz,
            window_error_m: None,
            meets_contract: false,
            source: StepSource::Configured,
        })
    }

    /// This step made `fine` times finer (a reference run): inside the same stability limit.
    pub fn finer(&self, p: &Params, fine: u32) -> StepChoice {
        let dt = self.dt_s / f64::from(fine.max(1));
        StepChoice {
            dt_s: dt,
            substeps: p.substeps_for(dt),
            window_error_m: None,
            meets_contract: false,
            source: StepSource::Configured,
            ..*self
        }
    }
}
