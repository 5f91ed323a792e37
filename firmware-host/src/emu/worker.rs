//! An emulator's thread with its stop flag, and the one way every emulator stops it: set
//! the flag, wake the thread, wait at most [`JOIN_TIMEOUT`], join it if it has finished
//! and otherwise detach it (it exits at its next check) rather than risk a deadlock.

use std::io;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long [`Worker::shutdown`] waits before detaching a stuck thread.
pub(crate) const JOIN_TIMEOUT: Duration = Duration::from_secs(2);
/// How often the shutdown looks whether the thread has finished.
const JOIN_POLL: Duration = Duration::from_millis(2);

/// A thread with a stop flag; stops and joins on drop.
#[derive(Debug)]
pub(crate) struct Worker {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Worker {
    /// Starts `body` on a thread called `name`; `stop` is the flag it watches.
    pub(crate) fn spawn(
        name: String,
        stop: Arc<AtomicBool>,
        body: impl FnOnce() + Send + 'static,
    ) -> io::Result<Worker> {
        let thread = std::thread::Builder::new().name(name).spawn(body)?;
        Ok(Worker { stop, thread: Some(thread) })
    }

    /// Whether the thread is still running.
    pub(crate) fn is_running(&self) -> bool {
        self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }

    /// Sets the stop flag, wakes the thread and joins it (see the module doc).
    pub(crate) fn shutdown(&mut self) {
        self.shutdown_nudging(|_| {});
    }

    /// [`Worker::shutdown`], calling `nudge` with the time waited so far between two looks
    /// (to unblock a thread stuck in a write, say).
    pub(crate) fn shutdown_nudging(&mut self, mut nudge: impl FnMut(Duration)) {
        self.stop.store(true, Ordering::SeqCst);
        let Some(thread) = self.thread.take() else {
            return;
        };
        thread.thread().unpark();
        let started = Instant::now();
        while !thread.is_finished() && started.elapsed() < JOIN_TIMEOUT {
            std::thread::sleep(JOIN_POLL);
            nudge(started.elapsed());
        }
        if thread.is_finished() {
            let _ = thread.join();
        }
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        self.shutdown();
    }
}
