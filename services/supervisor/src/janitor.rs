//! The removal of dead nodes' iceoryx2 resources, on a thread of its own below the run loop.
//!
//! A killed stage leaves its node's resources behind (port tags, connections, data segments, the
//! node's folder under the iceoryx2 root). Removing them is file-system work of unknown length:
//! a dead stage's node took tens of milliseconds on a loaded machine, where unlinks wait on the
//! journal. It used to run in the run loop on the Health tick, so that a death learned meanwhile
//! (the reaper's exit) was decided and published only once the removal was over: the alert
//! stage's kill -9 was reported by Health 28 ms after the kill (budget 12 ms) with the machine
//! running all along (docs/soak.md). Here it never holds up the loop: the thread runs at the
//! ordinary priority (SCHED_OTHER, below the supervisor's SCHED_FIFO loop, on the same CPUs) and
//! the loop does not wait for it. A restarted stage does not need it either: iceoryx2 removes dead
//! nodes when a node is created.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Runs `work` every `period` on its own thread at the ordinary priority until dropped; `work`
/// returns how many dead nodes it removed (logged with the time it took).
pub struct Janitor {
    stop: Arc<AtomicBool>,
    wake: crossbeam::channel::Sender<()>,
    handle: Option<JoinHandle<()>>,
}

impl Janitor {
    pub fn start(
        period: Duration,
        mut work: impl FnMut() -> usize + Send + 'static,
    ) -> std::io::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let (wake, woken) = crossbeam::channel::bounded::<()>(1);
        let flag = stop.clone();
        let handle = std::thread::Builder::new()
            .name("janitor".into())
            .spawn(move || {
                ordinary_priority();
                while !flag.load(Ordering::SeqCst) {
                    let t0 = Instant::now();
                    let removed = work();
                    if removed > 0 {
                        tracing::info!(
                            "removed the stale iceoryx2 resources of {removed} dead node(s) in {:.1} ms",
                            t0.elapsed().as_secs_f64() * 1e3
                        );
                    }
                    // Woken early only to stop.
                    let _ = woken.recv_timeout(period);
                }
            })?;
        Ok(Self {
            stop,
            wake,
            handle: Some(handle),
        })
    }
}

impl Drop for Janitor {
    /// Stops the thread; a removal in progress is finished first.
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        let _ = self.wake.try_send(());
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// The calling thread to SCHED_OTHER (it inherited the supervisor's SCHED_FIFO, if any): a thread
/// at the loop's own FIFO priority on the loop's CPU would not be preempted by it. Lowering one's
/// own priority needs no privilege; a refusal leaves the thread as it was.
fn ordinary_priority() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: plain syscall on the calling thread (pid 0).
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) } != 0 {
        tracing::warn!(
            "janitor: cannot lower its priority: {}",
            std::io::Error::last_os_error()
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The thread's scheduling policy, from the calling thread.
    fn policy() -> i32 {
        // SAFETY: plain syscall on the calling thread.
        unsafe { libc::sched_getscheduler(0) }
    }

    #[test]
    fn a_removal_in_progress_holds_up_nobody_but_the_drop() {
        // The work blocks until released: the caller goes on meanwhile (it only waits when it
        // drops the janitor, for the removal in progress to finish).
        let (started_tx, started) = crossbeam::channel::bounded::<i32>(1);
        let (release, released) = crossbeam::channel::bounded::<()>(1);
        let janitor = Janitor::start(Duration::from_millis(1), move || {
            let _ = started_tx.try_send(policy());
            let _ = released.recv();
            1
        })
        .unwrap();
        let policy_seen = started.recv_timeout(Duration::from_secs(10)).unwrap();
        assert_eq!(policy_seen, libc::SCHED_OTHER);
        // Still blocked, and we run: the work is not on our thread.
        assert!(started.try_recv().is_err());
        release.send(()).unwrap();
        // The next pass's wait ends with the sender; the drop waits for that pass.
        drop(release);
        drop(janitor);
    }

    #[test]
    fn it_runs_every_period_and_stops_when_dropped() {
        let (tx, rx) = crossbeam::channel::unbounded::<()>();
        let janitor = Janitor::start(Duration::from_millis(1), move || {
            let _ = tx.send(());
            0
        })
        .unwrap();
        for _ in 0..3 {
            rx.recv_timeout(Duration::from_secs(10)).unwrap();
        }
        drop(janitor);
        while rx.try_recv().is_ok() {}
        // Dropped: the closure (and its sender) is gone with the thread.
        assert!(rx.recv_timeout(Duration::from_millis(50)).is_err());
    }
}
