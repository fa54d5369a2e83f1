//! Child processes the tests start: killed and reaped when their guard drops, so a test that fails
//! (a panic unwinds through the guard) leaves nothing running.

#![allow(dead_code)]

use std::ops::{Deref, DerefMut};
use std::process::{Child, Command, Output};

/// A spawned child that is killed (SIGKILL) and waited for when dropped, unless it already ended
/// or was handed back with [`Guarded::wait_with_output`].
#[derive(Debug)]
pub struct Guarded {
    child: Option<Child>,
}

/// `Command::spawn`, guarded.
pub trait SpawnGuarded {
    fn spawn_guarded(&mut self) -> std::io::Result<Guarded>;
}

impl SpawnGuarded for Command {
    fn spawn_guarded(&mut self) -> std::io::Result<Guarded> {
        self.spawn().map(|c| Guarded { child: Some(c) })
    }
}

impl Guarded {
    /// Waits for the end and reads the piped output (as `Child::wait_with_output`).
    pub fn wait_with_output(mut self) -> std::io::Result<Output> {
        match self.child.take() {
            Some(c) => c.wait_with_output(),
            None => Err(std::io::Error::other("the child was already taken")),
        }
    }

    fn inner(&self) -> &Child {
        // `child` is None only inside `wait_with_output` and `drop`, which consume the guard.
        self.child.as_ref().unwrap_or_else(|| unreachable!())
    }
}

impl Deref for Guarded {
    type Target = Child;
    fn deref(&self) -> &Child {
        self.inner()
    }
}

impl DerefMut for Guarded {
    fn deref_mut(&mut self) -> &mut Child {
        self.child.as_mut().unwrap_or_else(|| unreachable!())
    }
}

impl Drop for Guarded {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take()
            && matches!(c.try_wait(), Ok(None))
        {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

#[test]
fn a_panicking_test_kills_its_child() {
    let mut cmd = Command::new("sleep");
    cmd.arg("60");
    let pid = std::sync::Arc::new(std::sync::Mutex::new(0u32));
    let p = pid.clone();
    let unwound = std::thread::spawn(move || {
        let child = cmd.spawn_guarded().expect("sleep runs");
        *p.lock().expect("pid") = child.id();
        panic!("a failing test");
    })
    .join();
    assert!(unwound.is_err(), "the thread panicked");
    let pid = *pid.lock().expect("pid");
    assert!(pid > 0);
    // Reaped: no such process any more (a zombie would still have its /proc entry).
    assert!(
        !std::path::Path::new(&format!("/proc/{pid}")).exists(),
        "process {pid} outlived its test"
    );
}
