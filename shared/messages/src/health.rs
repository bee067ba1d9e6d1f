//! Health: the supervisor's view of every stage, published on an interval and on every change.
//!
//! For Health, `seq` counts Health publications (from 1), `t_acquired_ns` is the supervisor's
//! publish time, and `stamps` stays zero.

use crate::stamps::Stamps;
use iceoryx2::prelude::*;

pub const MAX_STAGES: usize = 16;
pub const STAGE_NAME_LEN: usize = 24;

/// Process state of a stage. 0 = unknown.
#[repr(u8)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StageStatus {
    Starting = 1,
    Alive = 2,
    Restarting = 3,
    Dead = 4,
}

impl StageStatus {
    pub fn from_u8(v: u8) -> Option<Self> {
        match v {
            1 => Some(StageStatus::Starting),
            2 => Some(StageStatus::Alive),
            3 => Some(StageStatus::Restarting),
            4 => Some(StageStatus::Dead),
            _ => None,
        }
    }
}

/// State of a stage's input topic as the supervisor sees it. 0 = unknown.
#[repr(u8)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InputStatus {
    Flowing = 1,
    Closed = 2,
    Recovered = 3,
}

impl InputStatus {
    pub fn from_u8(v: u8) -> Option<Self> {
        match v {
            1 => Some(InputStatus::Flowing),
            2 => Some(InputStatus::Closed),
            3 => Some(InputStatus::Recovered),
            _ => None,
        }
    }
}

/// Fault bits of a stage and of the whole pipeline (`StageHealth::faults`, `Health::faults`).
pub mod fault {
    /// The process exited or was killed.
    pub const CRASHED: u32 = 1 << 0;
    /// Being restarted (backoff running).
    pub const RESTARTING: u32 = 1 << 1;
    /// Dead and no longer restarted (restart budget spent).
    pub const DEAD: u32 = 1 << 2;
    /// Its output topic missed its deadline.
    pub const OUTPUT_SILENT: u32 = 1 << 3;
    /// A hop into this stage exceeded its latency budget.
    pub const HOP_BUDGET: u32 = 1 << 4;
    /// The end-to-end latency up to this stage exceeded its budget.
    pub const END_TO_END_BUDGET: u32 = 1 << 5;
    /// Its input topic is closed (the upstream stage is down).
    pub const INPUT_CLOSED: u32 = 1 << 6;
    /// It could not be started.
    pub const START_FAILED: u32 = 1 << 7;
    /// Its hardware source refuses it permanently (login refused, unknown host, wrong
    /// firmware; which, in `StageHealth::source_errors`): retrying will not cure it.
    pub const SOURCE_REFUSED: u32 = 1 << 8;
    /// A recorder that cannot write (disk full, I/O error, a directory it cannot create: the
    /// error in `StageHealth::write_error`): it drops and counts every sample
    /// (`StageHealth::dropped`) and tries a new file every second. A recorder is an observer:
    /// shown, never an alert FAULT.
    pub const NOT_RECORDING: u32 = 1 << 9;
    /// Samples were not recorded since the last Health (queue full: the disk did not keep up; a
    /// write failed; overwritten before the recorder read them): `StageHealth::dropped` grew.
    pub const DROPPING: u32 = 1 << 10;
}

/// Kinds of stage (`StageHealth::flags`).
pub mod stage_flag {
    /// Off the safety path (the view, the recorder): it only subscribes, so its faults are shown
    /// and it is restarted like any stage, but they never make the alert state FAULT.
    pub const OBSERVER: u8 = 1 << 0;
    /// Publishes the neural estimate, the second opinion: its lateness or silence is the alert
    /// stage's own `neural_missing` notice, not a FAULT; its death (crashed, dead) still is.
    pub const NEURAL: u8 = 1 << 1;
}

#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("clearance::StageHealth")]
pub struct StageHealth {
    /// Stage name (e.g. "fk"), zero-padded UTF-8.
    pub name: [u8; STAGE_NAME_LEN],
    /// Process id, 0 when not running.
    pub pid: u32,
    pub restarts: u32,
    pub budget_violations: u64,
    pub deadline_misses: u64,
    /// Last seq seen on the stage's output topic.
    pub last_seq: u64,
    /// [`StageStatus`] as u8.
    pub status: u8,
    /// [`InputStatus`] as u8.
    pub input: u8,
    /// [`stage_flag`] bits (what kind of stage this is; fixed for a run).
    pub flags: u8,
    pub _pad: [u8; 1],
    /// [`fault`] bits currently active.
    pub faults: u32,
    /// Samples its output topic carried per second over the last Health period.
    pub rate_hz: f32,
    /// The source stage only: ticks published more than one period late so far (a late tick
    /// is published late, never skipped; see acquire's pacer).
    pub late_outputs: u32,
    /// The source stage only: [`crate::arm_state::source_error`] bits of its newest sample (permanent
    /// errors of the hardware: login refused, unknown host, wrong firmware); 0 = none.
    pub source_errors: u32,
    /// A recorder only: the OS error (errno) of its failed write while [`fault::NOT_RECORDING`]
    /// is set (28 = no space left on the device); 0 = none, or not an OS error.
    pub write_error: u32,
    /// A recorder only: samples of the pipeline it did not record so far (every process of the
    /// stage together): dropped because its queue was full or a write failed, or overwritten in
    /// its subscriber buffers before it read them (the recorder's status, `RecordStatus`).
    pub dropped: u64,
}

impl StageHealth {
    pub const EMPTY: StageHealth = StageHealth {
        name: [0; STAGE_NAME_LEN],
        pid: 0,
        restarts: 0,
        budget_violations: 0,
        deadline_misses: 0,
        last_seq: 0,
        status: 0,
        input: 0,
        flags: 0,
        _pad: [0; 1],
        faults: 0,
        rate_hz: 0.0,
        late_outputs: 0,
        source_errors: 0,
        write_error: 0,
        dropped: 0,
    };

    pub fn new(name: &str) -> Self {
        StageHealth {
            name: crate::fixed_str(name),
            ..Self::EMPTY
        }
    }

    pub fn name(&self) -> &str {
        crate::str_of(&self.name)
    }

    pub fn status(&self) -> Option<StageStatus> {
        StageStatus::from_u8(self.status)
    }

    pub fn input(&self) -> Option<InputStatus> {
        InputStatus::from_u8(self.input)
    }

    /// Off the safety path: see [`stage_flag::OBSERVER`].
    pub fn is_observer(&self) -> bool {
        self.flags & stage_flag::OBSERVER != 0
    }

    /// Publishes the neural estimate: see [`stage_flag::NEURAL`].
    pub fn is_neural(&self) -> bool {
        self.flags & stage_flag::NEURAL != 0
    }

    /// Alive with no active fault.
    pub fn is_healthy(&self) -> bool {
        self.status() == Some(StageStatus::Alive) && self.faults == 0
    }
}

#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("clearance::Health")]
pub struct Health {
    pub seq: u64,
    pub t_acquired_ns: u64,
    pub stamps: Stamps,
    /// Number of entries of `stages` in use.
    pub stage_count: u32,
    /// OR of the faults of every stage on the safety path (observers excluded).
    pub faults: u32,
    pub stages: [StageHealth; MAX_STAGES],
}

impl Health {
    pub const EMPTY: Health = Health {
        seq: 0,
        t_acquired_ns: 0,
        stamps: Stamps {
            acquire_ns: 0,
            fk_ns: 0,
            distance_ns: 0,
            infer_ns: 0,
            alert_ns: 0,
        },
        stage_count: 0,
        faults: 0,
        stages: [StageHealth::EMPTY; MAX_STAGES],
    };

    pub fn stages(&self) -> &[StageHealth] {
        &self.stages[..(self.stage_count as usize).min(MAX_STAGES)]
    }

    pub fn stage(&self, name: &str) -> Option<&StageHealth> {
        self.stages().iter().find(|s| s.name() == name)
    }
}
