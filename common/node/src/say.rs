//! Printing that survives pipes and shared logs. `uam sim | head -3` closes stdout after three
//! lines and the run must still write all its files: Rust's `println!` panics on a closed pipe
//! (EPIPE, as Rust ignores SIGPIPE), so uam prints through [`out`] / [`err`], which drop what a
//! closed stream cannot take. And a process's stdout and stderr share one log (the launcher's),
//! where an unbuffered stderr writes each piece of a format on its own and another line can land
//! between them: each line here is formatted first and written in one write.

use std::io::Write;

/// Writes `args` to stdout in one write; a closed or failing stdout is ignored.
pub fn out(args: std::fmt::Arguments) {
    let _ = std::io::stdout()
        .lock()
        .write_all(args.to_string().as_bytes());
}

/// Writes `args` to stderr in one write; a closed or failing stderr is ignored.
pub fn err(args: std::fmt::Arguments) {
    let _ = std::io::stderr()
        .lock()
        .write_all(args.to_string().as_bytes());
}

/// A line on stdout, whole, that never panics on a closed stdout.
#[macro_export]
macro_rules! outln {
    () => { $crate::say::out(format_args!("\n")) };
    ($($t:tt)*) => { $crate::say::out(format_args!("{}\n", format_args!($($t)*))) };
}

/// Text on stdout that never panics on a closed stdout.
#[macro_export]
macro_rules! out {
    ($($t:tt)*) => { $crate::say::out(format_args!($($t)*)) };
}

/// A line on stderr, whole, that never panics on a closed stderr.
#[macro_export]
macro_rules! errln {
    () => { $crate::say::err(format_args!("\n")) };
    ($($t:tt)*) => { $crate::say::err(format_args!("{}\n", format_args!($($t)*))) };
}
