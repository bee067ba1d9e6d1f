//! The supervisor's exit codes, for an external restarter (systemd, a shell loop).
//!
//! | code | meaning | what a restarter should do |
//! | ---- | ------- | -------------------------- |
//! | 0 | clean end: the scenario finished, max_seconds passed, or SIGINT/SIGTERM | nothing (or start the next run) |
//! | 1 | internal error of the supervisor | restart |
//! | 2 | configuration error (file, field, value named on stderr) | do not restart: fix the file |
//! | 3 | a stage kept failing and its restart limit was reached | restart the whole pipeline (after a pause) |
//! | 4 | iceoryx2 error (shared memory, node, service) | clean up, then restart |
//! | 5 | a stage binary is missing or cannot be started | do not restart: build or install it |
//! | 6 | real-time settings marked `required` were refused by the system (a stage exited 77, or the supervisor's own) | do not restart: grant them (deploy/realtime.conf) or relax the file |

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExitCode {
    Ok = 0,
    Internal = 1,
    Config = 2,
    GaveUp = 3,
    Ipc = 4,
    SpawnFailed = 5,
    RealtimeRefused = 6,
}

impl ExitCode {
    pub fn code(self) -> i32 {
        self as i32
    }
}
