//! One period's transport-free parts, shared by the in-process pipeline and the processes:
//! a controller's answer on the wire ([`respond::Responder`]), the screening of a received
//! command ([`screen()`]), the per-UAM port counters ([`PortStats`]) and what a plant loop
//! drives ([`Backend`]). Nothing here knows iceoryx2: `uam sim` and the plant library link
//! this crate, the processes reach it through `uam-node`.

pub mod backend;
pub mod estimation;
pub mod port_stats;
pub mod respond;
pub mod screen;

pub use backend::{Backend, SummaryCore, TickOutcome};
pub use estimation::{estimator_config, linear_entries, Estimation};
pub use port_stats::PortStats;
pub use respond::Responder;
pub use screen::screen;
