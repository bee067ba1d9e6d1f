//! `clearance-alert --pause SECONDS`: a short-lived publisher of one audio pause request on
//! `clearance/alarm_pause`, for the status-line terminal. It waits for the alert stage's answer
//! on `clearance/alarm_audio` (which names the request by pid and seq), so that it never exits
//! before its request was taken, and says what became of it.

use anyhow::{bail, Result};
use clearance_alert::status::pause_countdown;
use clearance_messages::alarm::answer;
use clearance_messages::{monotonic_ns, services, AlarmAudio, AlarmPause, PauseSource};
use clearance_runtime::{create_node, Isolation, Output, PolledInput};
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

/// How long to wait for the alert stage to be there and to answer.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(10);

pub fn request(isolation: &Isolation, seconds: u32) -> Result<String> {
    let pid = std::process::id();
    let node =
        create_node::<ipc::Service>(&format!("alert-pause-{pid}"), &isolation.iox_config()?)?;
    let out = Output::<ipc::Service, AlarmPause>::open(&node, services::ALARM_PAUSE)?;
    let audio = PolledInput::<ipc::Service, AlarmAudio>::open(&node, services::ALARM_AUDIO)?;
    let end = Instant::now() + ANSWER_TIMEOUT;
    // The alert stage publishes its sound's state and subscribes to the requests.
    while audio.publishers() == 0 || out.subscribers() == 0 {
        if Instant::now() > end {
            bail!(
                "no alert stage answers under this isolation (prefix {:?}): is the pipeline running, with the same --config?",
                isolation.prefix.as_deref().unwrap_or("")
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let seq = 1;
    let requester = format!("terminal pid {pid}");
    out.publish(AlarmPause::new(
        seq,
        seconds,
        PauseSource::Terminal,
        &requester,
        monotonic_ns(),
    ))?;
    loop {
        let mut answered = None;
        audio.receive_pending(|a| {
            if a.request_pid == pid && a.request_seq == seq {
                answered = Some(*a);
            }
        })?;
        if let Some(a) = answered {
            return Ok(match a.answer {
                answer::PAUSED => format!(
                    "{} (the display still shows the alarm; a higher priority or contact sounds at once)",
                    a.paused_for(monotonic_ns())
                        .map_or_else(|| "AUDIO PAUSED".into(), pause_countdown)
                ),
                _ => "nothing sounds: nothing to pause (logged)".into(),
            });
        }
        if Instant::now() > end {
            bail!("the alert stage did not answer the request within {ANSWER_TIMEOUT:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}
