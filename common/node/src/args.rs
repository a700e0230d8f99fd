//! The command line every process of a run takes (the launcher passes it), the knob policy,
//! and the reading of the launcher's parameter file.

use std::path::PathBuf;

use uam_rt::WaitStrategy;

use crate::wait::{Mode, LOCKSTEP_SPIN_NS};

/// The flags every process of a run takes, plant side and controllers alike (the launcher
/// passes them).
#[derive(clap::Args, Debug, Clone)]
pub struct ProcessArgs {
    /// Run instance: services under uam/<instance>/, iceoryx2 prefix uam_<instance>_.
    #[arg(long)]
    pub instance: String,
    /// Resolved parameters (TOML written by the launcher).
    #[arg(long)]
    pub params: PathBuf,
    /// lockstep | realtime
    #[arg(long, default_value = "lockstep", value_parser = choice::<Mode>("mode"))]
    pub mode: Mode,
    /// Realtime wait: sleep | spin | spin:NS | event (event: lockstep waits block on events).
    #[arg(long, default_value = "sleep")]
    pub strategy: WaitStrategy,
    /// Stats file written at exit.
    #[arg(long)]
    pub stats: Option<PathBuf>,
    /// Pin to this CPU.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// SCHED_FIFO priority in realtime (default: plant side 80, controllers 70).
    #[arg(long)]
    pub fifo_priority: Option<i32>,
    /// Do not ask for SCHED_FIFO/mlockall in realtime.
    #[arg(long)]
    pub no_rt: bool,
    /// Give up if the peers (and a backend's bring-up) are not there within this, ms.
    #[arg(long, default_value_t = 20_000)]
    pub startup_timeout_ms: u64,
    /// Give up if a peer falls silent for this long, ms.
    #[arg(long, default_value_t = 2_000)]
    pub peer_timeout_ms: u64,
    /// Lockstep: yield-poll this long before sleeping, us (longer: faster on an idle machine,
    /// slower on a loaded one).
    #[arg(long, default_value_t = LOCKSTEP_SPIN_NS / 1000)]
    pub spin_us: u64,
}

impl ProcessArgs {
    /// Reads and validates the launcher's parameter file.
    pub fn read_params(&self) -> Result<uam_model::params::Params, String> {
        read_params(&self.params).map_err(|e| format!("parameters: {e}"))
    }

    /// The RT knobs to ask for, with `fifo_default` unless a priority was given.
    pub fn knobs(&self, fifo_default: i32) -> uam_rt::RtKnobs {
        knobs_for(
            self.mode,
            !self.no_rt,
            self.fifo_priority.unwrap_or(fifo_default),
            self.cpu,
        )
    }
}

/// The flags of a controller process.
#[derive(clap::Args, Debug, Clone)]
pub struct ControllerArgs {
    #[command(flatten)]
    pub p: ProcessArgs,
    /// Realtime phase after the plant's tick, us (default: half a period; 0 with event).
    #[arg(long)]
    pub offset_us: Option<u64>,
    /// The role the launcher starts this process as (`leader` or `follower`); a binary given
    /// another role than its own refuses to start. Every controller takes it, so a built-in
    /// binary and a replacement (`uam run --follower-bin`) share one command line.
    #[arg(long)]
    pub role: Option<String>,
}

/// The RT knobs a process asks for: SCHED_FIFO, mlockall and pinning in realtime, only a
/// 1 ns timer slack in lockstep (its short sleeps would otherwise be stretched by 50 us).
pub fn knobs_for(mode: Mode, rt: bool, fifo_priority: i32, cpu: Option<usize>) -> uam_rt::RtKnobs {
    match (mode, rt) {
        (Mode::Realtime, true) => uam_rt::RtKnobs {
            fifo_priority: Some(fifo_priority),
            mlockall: true,
            cpu,
            timer_slack_ns: Some(1),
        },
        _ => uam_rt::RtKnobs {
            fifo_priority: None,
            mlockall: false,
            cpu,
            timer_slack_ns: Some(1),
        },
    }
}

/// Reads the resolved parameters a launcher wrote (complete TOML, validated).
pub fn read_params(path: &std::path::Path) -> Result<uam_model::params::Params, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let p: uam_model::params::Params = toml::from_str(&text)
        .map_err(|e| format!("{}: {}", path.display(), e.to_string().replace('\n', " ")))?;
    p.validate()
        .map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(p)
}

/// A clap value parser for an enum that derives `clap::ValueEnum`, with the project's
/// one-line error (`unknown scenario `loop` (expected hover, study1, ... or step)`) instead of
/// clap's two-line one with its `[possible values: ...]` line.
pub fn choice<T: clap::ValueEnum + Clone + Send + Sync + 'static>(
    what: &'static str,
) -> impl Fn(&str) -> Result<T, String> + Clone + Send + Sync + 'static {
    move |s: &str| {
        T::from_str(s, false).map_err(|_| {
            let names: Vec<String> = T::value_variants()
                .iter()
                .filter_map(|v| v.to_possible_value())
                .map(|v| v.get_name().to_string())
                .collect();
            let expected = match names.split_last() {
                Some((last, rest)) if !rest.is_empty() => format!("{} or {last}", rest.join(", ")),
                Some((last, _)) => last.clone(),
                None => String::new(),
            };
            format!("unknown {what} `{s}` (expected {expected})")
        })
    }
}
