//! One process of a run, plant side or controller: the iceoryx2 transport ([`transport`],
//! [`shm`]), stopping ([`stop`]), waiting ([`wait`]), the command line every process takes
//! ([`args`]) and the run's plan it reads instead ([`plan`]), the stats file
//! ([`stats_file`]), the two loops ([`plant_loop`] over a [`Backend`], [`controller_loop`]
//! over a `uam_control::Controller` through its [`Responder`]; both from `uam-tick`, which
//! knows no transport) and the one-line exit ([`exit`]).

// Numeric kernels index several fixed-size arrays with one joint or axis index; iterator
// chains there hide which index is which.
#![allow(clippy::needless_range_loop)]

// outln!/errln!: whole lines, and a closed pipe is no panic (say.rs).
#[macro_use]
pub mod say;

pub mod args;
pub mod controller_loop;
pub mod exit;
mod heartbeat;
pub mod live;
pub mod plan;
pub mod plant_loop;
mod plant_ports;
pub mod ports;
pub mod root;
pub mod shm;
pub mod stats_file;
pub mod stop;
pub mod transport;
pub mod wait;

pub use args::{
    knobs_for, read_params, ControllerArgs, FlightArgs, LoopArgs, ProcessArgs, ScenarioArgs,
};
pub use controller_loop::{serve_controller, LoopError};
pub use exit::{chain, exit};
pub use live::{stats_service_name, Live};
pub use plan::{PlantKind, RunPlan, PLAN_FILE};
pub use plant_loop::serve;
// The transport-free parts of a period, for the processes' mains.
pub use stats_file::{
    read_stats, write_json, write_stats, End, IoCounters, ProcessStats, ReadStats,
};
pub use stop::{install_signal_handlers, stop_requested, stop_signal};
pub use transport::{
    check_instance, cleanup_stale, config, list_services, node, pubsub, release_instance,
    service_name, shm_instances, Ipc, IpcError, Released, Rx, ServiceEntry, Topic, Tx,
    MAX_INSTANCE_LEN, MAX_NODES, MAX_PUBLISHERS, MAX_SUBSCRIBERS,
};
pub use uam_tick::{screen, Backend, PortStats, Responder, SummaryCore, TickOutcome};
pub use wait::{Mode, Poller, LOCKSTEP_SLEEP_NS, LOCKSTEP_SPIN_NS};
