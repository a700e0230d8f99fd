//! Printing that survives pipes: `uam sim | head -3` closes stdout after three lines, and the
//! run must still write all its files. Rust's `outln!` panics on a closed pipe (EPIPE, as
//! Rust ignores SIGPIPE), so every line of uam goes through [`out`] / [`err`], which drop
//! what a closed stream cannot take and let the command finish its work.

use std::io::Write;

/// Writes `args` to stdout; a closed or failing stdout is ignored (nothing is retried).
pub fn out(args: std::fmt::Arguments) {
    let _ = std::io::stdout().lock().write_fmt(args);
}

/// Writes `args` to stderr; a closed or failing stderr is ignored.
pub fn err(args: std::fmt::Arguments) {
    let _ = std::io::stderr().lock().write_fmt(args);
}

/// `outln!` that never panics on a closed stdout.
#[macro_export]
macro_rules! outln {
    () => { $crate::say::out(format_args!("\n")) };
    ($($t:tt)*) => { $crate::say::out(format_args!("{}\n", format_args!($($t)*))) };
}

/// `print!` that never panics on a closed stdout.
#[macro_export]
macro_rules! out {
    ($($t:tt)*) => { $crate::say::out(format_args!($($t)*)) };
}

/// `errln!` that never panics on a closed stderr.
#[macro_export]
macro_rules! errln {
    () => { $crate::say::err(format_args!("\n")) };
    ($($t:tt)*) => { $crate::say::err(format_args!("{}\n", format_args!($($t)*))) };
}
