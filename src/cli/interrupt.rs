//! Ctrl-C (SIGINT), SIGTERM and SIGHUP as a flag, so that a run stops reading input and finishes its
//! outputs (the `.rrd` footer, the CSV files, the mesh) instead of dying mid-file. The signal is kept:
//! the command exits with the shell's status for it (128 + its number: 130 for Ctrl-C) once its
//! outputs are whole. A second signal while the first is being handled ends the process at once
//! (signal-hook's conditional shutdown: `_exit`, which is safe inside a handler), except for the
//! plant service ([`Interrupt::install_patient`]), whose stop writes the totals: there a second signal
//! is noted and the stop goes on, and only a third ends the process at once.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

#[cfg(unix)]
use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
#[cfg(not(unix))]
const SIGINT: i32 = 2;

/// Set once SIGINT, SIGTERM or SIGHUP arrived.
#[derive(Debug, Clone, Default)]
pub struct Interrupt {
    flag: Arc<AtomicBool>,
    /// The number of the signal that set the flag (0: none yet).
    signal: Arc<AtomicUsize>,
    /// A signal arrived while the flag was already set.
    repeated: Arc<AtomicBool>,
}

impl Interrupt {
    /// A flag that nothing sets (non-Unix, or when the handlers cannot be installed).
    pub fn never() -> Interrupt {
        Interrupt::default()
    }

    /// Installs the handlers (process-wide; calling it again adds a second flag).
    #[cfg(unix)]
    pub fn install() -> std::io::Result<Interrupt> {
        use signal_hook::flag;
        let me = Interrupt::default();
        for sig in [SIGINT, SIGTERM, SIGHUP] {
            // Registered first, so it sees the flag as the previous signal left it: set means this is
            // the second signal.
            flag::register_conditional_shutdown(sig, 128 + sig, me.flag.clone())?;
            flag::register_usize(sig, me.signal.clone(), sig as usize)?;
            flag::register(sig, me.flag.clone())?;
        }
        Ok(me)
    }

    #[cfg(not(unix))]
    pub fn install() -> std::io::Result<Interrupt> {
        Ok(Interrupt::default())
    }

    /// Installs handlers under which the first signal sets the flag and the second sets
    /// [`Interrupt::repeated`]; only a third ends the process at once (a stop that hangs can still be
    /// ended from the keyboard). For a stop that must finish (the service's totals). The exit status
    /// is the first signal's.
    #[cfg(unix)]
    pub fn install_patient() -> std::io::Result<Interrupt> {
        use signal_hook::flag;
        let me = Interrupt::default();
        for sig in [SIGINT, SIGTERM, SIGHUP] {
            // Registered first: it sees `repeated` as the earlier signals left it.
            flag::register_conditional_shutdown(sig, 128 + sig, me.repeated.clone())?;
            let (was, repeated, number) = (me.flag.clone(), me.repeated.clone(), me.signal.clone());
            // Runs before the flag is set by this signal.
            // SAFETY: the action only loads and stores atomics (async-signal-safe), allocates
            // nothing and takes no lock.
            unsafe {
                signal_hook::low_level::register(sig, move || {
                    if was.load(Ordering::SeqCst) {
                        repeated.store(true, Ordering::SeqCst);
                    } else {
                        number.store(sig as usize, Ordering::SeqCst);
                    }
                })?;
            }
            flag::register(sig, me.flag.clone())?;
        }
        Ok(me)
    }

    #[cfg(not(unix))]
    pub fn install_patient() -> std::io::Result<Interrupt> {
        Ok(Interrupt::default())
    }

    /// Whether a signal came again during the stop ([`Interrupt::install_patient`]).
    pub fn repeated(&self) -> bool {
        self.repeated.load(Ordering::Relaxed)
    }

    /// The flag itself, for code that polls an `AtomicBool` (the pipeline's workers).
    pub fn flag(&self) -> &AtomicBool {
        &self.flag
    }

    pub fn is_set(&self) -> bool {
        self.flag.load(Ordering::Relaxed)
    }

    /// The signal that arrived, by name and number.
    pub fn signal(&self) -> Option<(&'static str, i32)> {
        if !self.is_set() {
            return None;
        }
        let n = self.signal.load(Ordering::SeqCst) as i32;
        #[cfg(unix)]
        match n {
            SIGHUP => return Some(("SIGHUP", SIGHUP)),
            SIGTERM => return Some(("SIGTERM", SIGTERM)),
            _ => {}
        }
        let _ = n;
        Some(("SIGINT", SIGINT))
    }

    /// The exit status after a signal: 128 + its number.
    pub fn exit_status(&self) -> Option<u8> {
        self.signal().map(|(_, n)| (128 + n) as u8)
    }
}
