//! What a gateway counts per forwarded service, and the one JSON file it writes at exit.
//!
//! The file is a process stats file the launcher reads like any other (`end`, `counters`,
//! `knobs`, `latency`), plus `gateway`: per direction what was forwarded, dropped (latest
//! value: a newer sample replaced one not yet forwarded), missing upstream (gaps in `seq`) and
//! rejected (wrong type or size on the wire, or failed validation), and for imports the
//! network hop: the original publisher's `stamp_pub_ns` to this gateway's re-publication on
//! iceoryx2, one way (both sides read one CLOCK_MONOTONIC: namespaces of one host).

use hdrhistogram::Histogram;
use uam_msg::RejectCounts;
use uam_rt::LatencySummary;

/// Counters of one forwarded service.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct Counters {
    pub forwarded: u64,
    pub dropped: u64,
    /// Sequence numbers that never reached this gateway (dropped before it).
    pub seq_gaps: u64,
    pub rejected_type: u64,
    pub rejected_size: u64,
    #[serde(flatten)]
    pub rejected: RejectCounts,
}

impl Counters {
    /// Counts the gap between the previous forwarded `seq` and this one.
    pub fn note_seq(&mut self, last: Option<u64>, seq: u64) {
        if let Some(l) = last {
            self.seq_gaps += seq.saturating_sub(l + 1);
        }
    }
}

/// One forwarded service in the stats file.
#[derive(Debug, serde::Serialize)]
pub struct ServiceStats {
    /// `export` (iceoryx2 to Zenoh) or `import` (Zenoh to iceoryx2).
    pub direction: &'static str,
    /// `leader/state`, ...
    pub service: String,
    pub key: String,
    #[serde(flatten)]
    pub counters: Counters,
    /// Imports only: publisher's stamp to re-published here, ns.
    pub hop_ns: Option<LatencySummary>,
}

/// A histogram of hop latencies, 1 ns to 100 s.
pub fn hop_histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 100_000_000_000, 3).expect("static histogram bounds")
}

#[derive(Debug, serde::Serialize)]
pub struct GatewayStats {
    pub instance: String,
    pub key_instance: String,
    pub mode: String,
    pub services: Vec<ServiceStats>,
}
