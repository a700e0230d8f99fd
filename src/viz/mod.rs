//! Foxglove-native views of a run: typed messages for the Plot panel, frame transforms and a
//! scene for the 3D panel, all built from trajectory rows, for the MCAP file
//! ([`crate::mcap_log`]) and the live WebSocket view ([`live`]).

mod channels;
mod entities;
pub mod live;
pub mod messages;
mod row;
pub mod scene;

pub use channels::{log_time_ns, RunChannels, CHANNELS, FIXED_EVERY};
pub use row::{RowLayout, Sample, SideSample};
