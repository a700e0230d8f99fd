//! The Zenoh configuration of a gateway: a config file if given, then the command line's
//! mode and endpoints on top. Multicast scouting is off unless asked for: a gateway talks to
//! the endpoints it is given, never to whatever answers on the local network.

use std::path::PathBuf;

use anyhow::{Context, Result};

#[derive(clap::Args, Debug, Clone)]
pub struct ZenohArgs {
    /// A Zenoh configuration file (JSON5); the flags below override it.
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
    /// peer | client (a client reaches others through a Zenoh router).
    #[arg(long, value_parser = ["peer", "client"])]
    pub mode: Option<String>,
    /// Listen on this Zenoh endpoint, e.g. tcp/127.0.0.1:7447 or tls/10.77.0.1:7447.
    #[arg(long)]
    pub listen: Vec<String>,
    /// Connect to this Zenoh endpoint.
    #[arg(long)]
    pub connect: Vec<String>,
    /// Also discover peers by multicast on the local network (off by default).
    #[arg(long)]
    pub multicast_scouting: bool,
}

fn json_list(v: &[String]) -> String {
    serde_json::to_string(v).expect("strings serialise")
}

pub fn build(a: &ZenohArgs) -> Result<zenoh::Config> {
    let mut c = match &a.zenoh_config {
        Some(f) => zenoh::Config::from_file(f)
            .map_err(|e| anyhow::anyhow!("{e}"))
            .with_context(|| format!("--zenoh-config {}", f.display()))?,
        None => zenoh::Config::default(),
    };
    let mut set = |key: &str, value: String| {
        c.insert_json5(key, &value)
            .map_err(|e| anyhow::anyhow!("zenoh config {key} = {value}: {e}"))
    };
    if let Some(m) = &a.mode {
        set("mode", format!("\"{m}\""))?;
    }
    if !a.listen.is_empty() {
        set("listen/endpoints", json_list(&a.listen))?;
    }
    if !a.connect.is_empty() {
        set("connect/endpoints", json_list(&a.connect))?;
        // An endpoint that is not up yet (the other gateway starts at the same time) is retried
        // in the background, every 100-500 ms, for ever: no connect timeout (-1), no exit.
        set("connect/timeout_ms", "-1".into())?;
        set("connect/exit_on_failure", "false".into())?;
        set(
            "connect/retry",
            r#"{"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 2}"#.into(),
        )?;
    }
    set(
        "scouting/multicast/enabled",
        a.multicast_scouting.to_string(),
    )?;
    Ok(c)
}
