//! How every process binary ends: success when its run completed or was stopped, else its
//! error chain as one line on stderr (never a backtrace, whatever RUST_BACKTRACE says) and a
//! failure code.

use std::process::ExitCode;

use crate::stats_file::End;

/// The whole error chain on one line.
pub fn chain(e: &anyhow::Error) -> String {
    e.chain()
        .map(|c| c.to_string())
        .collect::<Vec<_>>()
        .join(": ")
}

/// A binary's exit code for the outcome of its run.
pub fn exit(r: anyhow::Result<End>) -> ExitCode {
    match r {
        Ok(End::Completed) | Ok(End::Stopped) => ExitCode::SUCCESS,
        Ok(End::Failed(e)) => {
            errln!("error: {e}");
            ExitCode::FAILURE
        }
        Err(e) => {
            errln!("error: {}", chain(&e));
            ExitCode::FAILURE
        }
    }
}
