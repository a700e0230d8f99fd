//! `uam top [INSTANCE]`: a live view of one run from its processes' stats services (the
//! library's `uam::top`), in the terminal's alternate screen; `q`, Esc or Ctrl-C quits, and
//! the terminal is restored on every exit (a guard, and a panic hook). Without an instance it
//! watches the only run of this user whose launcher is alive (the entries `uam ls` reads).

use std::io::{IsTerminal, Write};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::Args;
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use ratatui::crossterm::terminal::{
    disable_raw_mode, enable_raw_mode, EnterAlternateScreen, LeaveAlternateScreen,
};
use ratatui::crossterm::{cursor, execute};
use ratatui::prelude::CrosstermBackend;
use ratatui::Terminal;
use uam::top::{draw, render_text, Feed};

use crate::run::registry;

#[derive(Args, Debug)]
pub struct TopArgs {
    /// The run to watch (default: the only run of this user that is running).
    pub instance: Option<String>,
    /// Print one frame as text once every process has reported (or after 5 s), and exit: no
    /// terminal needed.
    #[arg(long)]
    pub once: bool,
}

/// The processes of `instance`'s run beside its loops, as its launcher's entry lists them.
fn beside(instance: &str) -> Vec<(String, u32)> {
    registry::read_all()
        .into_iter()
        .filter(|(_, e)| e.instance == instance)
        .flat_map(|(_, e)| e.processes)
        .filter(|p| !["plant", "leader", "follower"].contains(&p.role.as_str()))
        .map(|p| (p.binary, p.pid))
        .collect()
}

/// The instance to watch: the one named, else the only live entry.
fn pick(named: Option<String>) -> Result<String> {
    if let Some(i) = named {
        uam_node::check_instance(&i)?;
        return Ok(i);
    }
    let live: Vec<String> = registry::read_all()
        .into_iter()
        .filter(|(_, e)| crate::ls::alive(e.launcher_pid))
        .map(|(_, e)| e.instance)
        .collect();
    match live.as_slice() {
        [] => {
            bail!("no run of this user is running (start one with `uam run`; `uam ls` lists runs)")
        }
        [one] => Ok(one.clone()),
        many => bail!(
            "{} runs are running ({}): name one, e.g. `uam top {}`",
            many.len(),
            many.join(", "),
            many[0]
        ),
    }
}

fn restore() {
    let _ = disable_raw_mode();
    let _ = execute!(std::io::stdout(), LeaveAlternateScreen, cursor::Show);
}

/// Raw mode and the alternate screen while it lives.
struct Screen;

impl Screen {
    fn enter() -> Result<Screen> {
        enable_raw_mode().context("terminal raw mode")?;
        let s = Screen;
        execute!(std::io::stdout(), EnterAlternateScreen, cursor::Hide)
            .context("alternate screen")?;
        Ok(s)
    }
}

impl Drop for Screen {
    fn drop(&mut self) {
        restore();
    }
}

fn once(feed: &mut Feed) -> Result<ExitCode> {
    let until = Instant::now() + Duration::from_secs(5);
    while feed.seen.iter().any(Option::is_none) && Instant::now() < until {
        feed.poll()?;
        std::thread::sleep(Duration::from_millis(50));
    }
    let text = render_text(feed, uam_rt::now_ns(), 160, 14);
    let _ = std::io::stdout().lock().write_all(text.as_bytes());
    Ok(ExitCode::SUCCESS)
}

pub fn run(a: TopArgs) -> Result<ExitCode> {
    let instance = pick(a.instance)?;
    let mut feed = Feed::open(&instance)?;
    feed.beside = beside(&instance);
    if a.once {
        return once(&mut feed);
    }
    if !std::io::stdout().is_terminal() {
        bail!("stdout is not a terminal (use `uam top --once` for one frame as text)");
    }
    uam_node::install_signal_handlers();
    let prev = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        restore();
        prev(info);
    }));
    let screen = Screen::enter()?;
    let mut term = Terminal::new(CrosstermBackend::new(std::io::stdout()))?;
    let ended = loop {
        feed.poll()?;
        let now = uam_rt::now_ns();
        term.draw(|f| draw(f, &feed, now))?;
        if feed.ended(now) {
            break true;
        }
        if uam_node::stop_requested() {
            break false;
        }
        if event::poll(Duration::from_millis(200))? {
            if let Event::Key(k) = event::read()? {
                let ctrl_c =
                    k.code == KeyCode::Char('c') && k.modifiers.contains(KeyModifiers::CONTROL);
                if k.kind == KeyEventKind::Press
                    && (ctrl_c || matches!(k.code, KeyCode::Char('q' | 'Q') | KeyCode::Esc))
                {
                    break false;
                }
            }
        }
    };
    drop(term);
    drop(screen);
    if ended {
        // The run's last figures stay readable after the alternate screen is gone.
        let (w, _) = ratatui::crossterm::terminal::size().unwrap_or((160, 14));
        let text = render_text(&feed, uam_rt::now_ns(), w, 14);
        let _ = std::io::stdout().lock().write_all(text.as_bytes());
        outln!("uam top: run {instance} ended");
    }
    Ok(ExitCode::SUCCESS)
}
