//! Progress on stderr for the long commands: a bar for batches (images rendered, extracted,
//! identified; a run's steps), a spinner for single long steps. Drawn only when stderr is a
//! terminal and `--quiet` was not given, so logs and pipes never see it; a line printed
//! through [`Progress::println`] goes above the bar (or plainly to stderr when there is none).

use std::io::IsTerminal;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use indicatif::{ProgressBar, ProgressStyle};

static QUIET: AtomicBool = AtomicBool::new(false);

/// `--quiet`: no progress at all.
pub fn set_quiet(quiet: bool) {
    QUIET.store(quiet, Ordering::Relaxed);
}

fn shown() -> bool {
    !QUIET.load(Ordering::Relaxed) && std::io::stderr().is_terminal()
}

/// A bar or spinner on a terminal, silence otherwise.
pub struct Progress(Option<ProgressBar>);

impl Progress {
    /// A spinner with a message.
    pub fn new() -> Self {
        if !shown() {
            return Self(None);
        }
        let pb = ProgressBar::new_spinner();
        pb.enable_steady_tick(Duration::from_millis(120));
        Self(Some(pb))
    }

    /// A bar of `total` steps, labelled `what`.
    pub fn bar(total: u64, what: &str) -> Self {
        if !shown() {
            return Self(None);
        }
        let pb = ProgressBar::new(total);
        pb.set_style(
            ProgressStyle::with_template("{msg:>12} [{bar:40}] {pos}/{len} {per_sec} eta {eta}")
                .expect("a valid template")
                .progress_chars("=> "),
        );
        pb.set_message(what.to_string());
        pb.enable_steady_tick(Duration::from_millis(200));
        Self(Some(pb))
    }

    /// The message (a spinner's text, a bar's label).
    pub fn say(&self, msg: &str) {
        if let Some(pb) = &self.0 {
            pb.set_message(msg.to_string());
        }
    }

    /// Moves the bar to `done` of `total` steps (a new total restarts it, for the next batch
    /// of a run), labelled `what`.
    pub fn step(&self, what: &str, done: u64, total: u64) {
        if let Some(pb) = &self.0 {
            if pb.length() != Some(total) {
                pb.set_length(total);
                pb.set_style(
                    ProgressStyle::with_template(
                        "{msg:>12} [{bar:40}] {pos}/{len} {per_sec} eta {eta}",
                    )
                    .expect("a valid template")
                    .progress_chars("=> "),
                );
            }
            pb.set_message(what.to_string());
            pb.set_position(done);
        }
    }

    /// Moves the bar to `done` steps.
    pub fn set(&self, done: u64) {
        if let Some(pb) = &self.0 {
            pb.set_position(done);
        }
    }

    /// Prints a line on stderr without breaking the bar.
    pub fn println(&self, line: &str) {
        match &self.0 {
            Some(pb) => pb.println(line),
            None => eprintln!("{line}"),
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        if let Some(pb) = &self.0 {
            pb.finish_and_clear();
        }
    }
}
