//! `uam top`'s library side: [`feed`] subscribes to a run's three stats services
//! (`uam/<instance>/<process>/stats`), [`view`] draws what it holds. The terminal, the keys
//! and the choice of instance are the binary's (`src/cmd_top.rs`); the view is a pure function
//! of the feed, so a test draws it on ratatui's `TestBackend`.

pub mod feed;
pub mod view;

pub use feed::{Feed, Seen};
pub use view::{draw, render_text};
