//! Ctrl-C (SIGINT), SIGTERM and SIGHUP as a flag, so that a run stops reading input and finishes its
//! outputs (the `.rrd` footer, the CSV files, the mesh) instead of dying mid-file. The signal is kept:
//! the command exits with the shell's status for it (128 + its number: 130 for Ctrl-C) once its
//! outputs are whole. A second signal while the first is being handled exits at once.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

const SIGHUP: i32 = 1;
const SIGINT: i32 = 2;
const SIGTERM: i32 = 15;

/// Set once SIGINT, SIGTERM or SIGHUP arrived.
#[derive(Debug, Clone, Default)]
pub struct Interrupt {
    flag: Arc<AtomicBool>,
    signal: Arc<AtomicI32>,
}

impl Interrupt {
    /// A flag that nothing sets (tests, non-Unix).
    pub fn never() -> Interrupt {
        Interrupt::default()
    }

    /// Installs the handlers (process-wide; calling it again adds a second flag).
    #[cfg(unix)]
    pub fn install() -> std::io::Result<Interrupt> {
        let me = Interrupt::default();
        for sig in [SIGINT, SIGTERM, SIGHUP] {
            let (flag, signal) = (me.flag.clone(), me.signal.clone());
            // SAFETY: the first signal only stores into atomics (async-signal-safe). A second one exits
            // the process from the handler, which is not strictly async-signal-safe (exit handlers run),
            // but the user has asked twice and the outputs are abandoned anyway.
            unsafe {
                signal_hook_registry::register(sig, move || {
                    if flag.swap(true, Ordering::SeqCst) {
                        std::process::exit(128 + sig);
                    }
                    signal.store(sig, Ordering::SeqCst);
                })?;
            }
        }
        Ok(me)
    }

    #[cfg(not(unix))]
    pub fn install() -> std::io::Result<Interrupt> {
        Ok(Interrupt::default())
    }

    /// The flag itself, for code that polls an `AtomicBool` (the pipeline's workers).
    pub fn flag(&self) -> &AtomicBool {
        &self.flag
    }

    pub fn is_set(&self) -> bool {
        self.flag.load(Ordering::Relaxed)
    }

    /// Sets the flag by hand, as signal `sig` does.
    pub fn set(&self, sig: i32) {
        self.signal.store(sig, Ordering::SeqCst);
        self.flag.store(true, Ordering::SeqCst);
    }

    /// The signal that arrived, by name and number.
    pub fn signal(&self) -> Option<(&'static str, i32)> {
        match self.signal.load(Ordering::SeqCst) {
            0 if self.is_set() => Some(("SIGINT", SIGINT)),
            0 => None,
            SIGHUP => Some(("SIGHUP", SIGHUP)),
            SIGTERM => Some(("SIGTERM", SIGTERM)),
            s => Some(("SIGINT", s)),
        }
    }

    /// The exit status after a signal: 128 + its number.
    pub fn exit_status(&self) -> Option<u8> {
        self.signal().map(|(_, n)| (128 + n) as u8)
    }
}
