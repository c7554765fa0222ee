//! A stop flag set by SIGINT/SIGTERM (Ctrl-C, `kill`, systemd stop) and
//! checked by the loop once a tick, so the loop ends through its own
//! SAFE-STOP path (zero velocity, `stopj`, final log flush) instead of
//! being killed mid-command.
//!
//! The handlers only store `true` into an atomic (signal-hook's
//! `flag::register`, async-signal-safe). With
//! [`StopFlag::on_termination_signals`] a *second* SIGINT or SIGTERM, once
//! the flag is already set, terminates the process at once with status
//! 128 + signal (for a loop that is stuck); the robot's own watchdog then
//! stops the arm (ROBOT_IO.md §5.1).

use std::io;
use std::os::raw::c_int;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

pub use signal_hook::consts::signal::{SIGINT, SIGTERM, SIGUSR1, SIGUSR2};

/// A shared stop request; cheap to clone (all clones share the flag).
#[derive(Debug, Clone, Default)]
pub struct StopFlag(Arc<AtomicBool>);

impl StopFlag {
    /// A flag that is not set and not tied to any signal.
    pub fn new() -> Self {
        Self::default()
    }

    /// A flag set by SIGINT and SIGTERM; a second one of either, with the
    /// flag already set, exits the process with status 128 + signal.
    pub fn on_termination_signals() -> io::Result<Self> {
        let flag = Self::new();
        for sig in [SIGINT, SIGTERM] {
            // Registered first, so on the first signal it still sees the
            // flag unset and does nothing; the next action then sets it.
            signal_hook::flag::register_conditional_shutdown(sig, 128 + sig, flag.0.clone())?;
            flag.register(sig)?;
        }
        Ok(flag)
    }

    /// Also sets the flag when `signal` arrives (no exit on a repeat).
    /// Fails for the signals that cannot be caught (SIGKILL, SIGSTOP) or
    /// that signal-hook forbids (SIGSEGV, SIGILL, SIGFPE, …).
    pub fn register(&self, signal: c_int) -> io::Result<()> {
        if signal_hook::consts::FORBIDDEN.contains(&signal) {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("signal {signal} cannot be handled"),
            ));
        }
        signal_hook::flag::register(signal, self.0.clone()).map(|_| ())
    }

    /// Whether a stop was requested (one relaxed atomic load: cheap enough
    /// for every tick).
    #[inline]
    pub fn is_set(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }

    /// Requests a stop (from another thread, a monitor, a test).
    pub fn set(&self) {
        self.0.store(true, Ordering::SeqCst);
    }

    /// Clears the request (before a new run).
    pub fn clear(&self) {
        self.0.store(false, Ordering::SeqCst);
    }

    /// The shared atomic, for code that wants to wait on it or hand it on.
    pub fn as_atomic(&self) -> &Arc<AtomicBool> {
        &self.0
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    #[test]
    fn flag_set_and_clear_shared_by_clones() {
        let a = StopFlag::new();
        let b = a.clone();
        assert!(!b.is_set());
        a.set();
        assert!(b.is_set());
        b.clear();
        assert!(!a.is_set());
    }

    #[test]
    fn raised_signal_sets_the_flag() {
        let flag = StopFlag::new();
        flag.register(SIGUSR1).unwrap();
        assert!(!flag.is_set());
        signal_hook::low_level::raise(SIGUSR1).unwrap();
        assert!(flag.is_set());
    }

    #[test]
    fn uncatchable_signals_are_refused() {
        let flag = StopFlag::new();
        assert!(flag.register(signal_hook::consts::SIGKILL).is_err());
        assert!(flag.register(signal_hook::consts::SIGSEGV).is_err());
    }
}
