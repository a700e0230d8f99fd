//! A controller's internal (dynamic) state, exposed for the closed-loop linearisation: the
//! states its discrete update carries from one period to the next (filters, integrators,
//! integrated references). Not used on the real-time path.

/// One internal state: its name and the perturbation size for finite differences (its unit).
#[derive(Debug, Clone)]
pub struct InternalState {
    pub name: String,
    pub scale: f64,
    /// Whether a mode report names it (filter states only echo the wrench, i.e. the plant's
    /// deformation, and would crowd out the coordinates that move).
    pub named: bool,
}

/// Read and overwrite a controller's internal state, in a fixed order.
pub trait Internal {
    fn internal_states(&self) -> Vec<InternalState>;
    fn internal(&self, out: &mut Vec<f64>);
    fn set_internal(&mut self, x: &[f64]);
}
