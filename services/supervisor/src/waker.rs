//! The wake path of the run loop: a thread with its own node whose notifier wakes the loop's
//! WaitSet when the reaper (a child exited) or the signal handler asks it to.

use anyhow::{anyhow, Result};
use iceoryx2::prelude::*;

/// Service the reaper and the signal handler notify to wake the main loop at once.
pub const WAKE_SERVICE: &str = "clearance/supervisor_wake";

pub enum WakeMsg {
    Wake,
    Stop,
}

/// A thread with its own node whose notifier wakes the main WaitSet when asked (ports are not
/// Send, so the reaper and the signal handler cannot notify themselves). Dropping it removes its
/// node, so that no resource of the run is left behind.
pub struct Waker {
    tx: crossbeam::channel::Sender<WakeMsg>,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl Waker {
    pub fn spawn(
        cfg: iceoryx2::config::Config,
        tx: crossbeam::channel::Sender<WakeMsg>,
        rx: crossbeam::channel::Receiver<WakeMsg>,
    ) -> Result<Self> {
        let (ready_tx, ready_rx) = crossbeam::channel::bounded::<Result<(), String>>(1);
        let handle = std::thread::Builder::new()
            .name("waker".into())
            .spawn(move || {
                let setup = || -> Result<_> {
                    let node =
                        clearance_runtime::create_node::<ipc::Service>("supervisor-waker", &cfg)?;
                    let notifier =
                        clearance_runtime::ipc::event::<ipc::Service>(&node, WAKE_SERVICE)?
                            .notifier_builder()
                            .create()
                            .map_err(|e| anyhow!("cannot notify on {WAKE_SERVICE}: {e:?}"))?;
                    Ok((node, notifier))
                };
                match setup() {
                    Ok((_node, notifier)) => {
                        let _ = ready_tx.send(Ok(()));
                        while let Ok(WakeMsg::Wake) = rx.recv() {
                            if let Err(e) = notifier.notify() {
                                tracing::warn!("wake notify: {e:?}");
                            }
                        }
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(format!("{e:#}")));
                    }
                }
            })?;
        ready_rx
            .recv()
            .map_err(|_| anyhow!("waker thread died"))?
            .map_err(|e| anyhow!(e))?;
        Ok(Self {
            tx,
            handle: Some(handle),
        })
    }
}

impl Drop for Waker {
    fn drop(&mut self) {
        let _ = self.tx.send(WakeMsg::Stop);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}
