//! The stage runtime every clearance service uses.
//!
//! - [`config`]: the pipeline TOML (`--config`), each stage's own section, and the
//!   `[isolation]` section (iceoryx2 prefix and root path), overridable by the environment
//!   variables `CLEARANCE_IOX_PREFIX` and `CLEARANCE_IOX_ROOT`.
//! - [`ipc`]: nodes, and the paired ports: a publisher with a notifier ([`Output`]), a
//!   subscriber with a listener ([`Input`]), with the one QoS every service is opened with.
//! - [`stage`]: the stage abstraction ([`Stage`]: one input sample in, one output sample out,
//!   plus start and stop) and its WaitSet loop: a deadline on the input, an interval tick for
//!   shutdown and Health, no busy-polling.
//! - [`source`]: the source role (a paced or event-driven producer: acquire's backends) and its
//!   loop: the wait for each due time, stamps, publishing, shutdown.
//! - [`sink`]: the sink role (several inputs, no pipeline output: alert, record, view) and its
//!   WaitSet loop: deadlines, the lost-wake-up re-arm, seq counts, a tick, shutdown.
//! - [`shutdown`]: SIGINT/SIGTERM through ctrlc setting a flag (iceoryx2's own signal handling
//!   is disabled everywhere).
//! - [`logging`]: tracing-subscriber init and iceoryx2's log level.
//! - [`pacing`]: absolute-deadline pacing on CLOCK_MONOTONIC (a source's fixed-rate schedule).
//! - [`realtime`]: a process's opt-in SCHED_FIFO, CPU affinity and mlockall, applied to itself
//!   from the `realtime` table the supervisor passes (`CLEARANCE_REALTIME`).
//! - [`leftovers`]: the last process of an isolation prefix removes what iceoryx2 leaves of it.
//! - [`watch`]: a pipeline watched from outside its sample path (the supervisor): topics read
//!   without a listener, nodes listed and the stale ones cleaned.
//!
//! Fail-safe rule of a stage whose input misses its deadline: it publishes nothing (it never
//! invents a sample), logs the miss, and resumes on the next fresh sample. Downstream, the
//! alert's own deadline turns the silence into FAULT; silence is never SAFE.

pub mod config;
pub mod error;
pub mod ipc;
pub mod leftovers;
pub mod logging;
pub mod pacing;
pub mod realtime;
pub mod shutdown;
pub mod sink;
pub mod source;
pub mod stage;
pub mod watch;

pub use config::{load_section, load_table, read_table, Isolation, StageSettings};
pub use error::RuntimeError;
pub use ipc::{create_node, register_presence, Input, Output, PolledInput};
pub use shutdown::Shutdown;
pub use sink::{run_sink, InputStats, Inputs, SinkInput, SinkSummary, Wake};
pub use source::{run_source, sleep_until_or, Source, SourceSummary};
pub use stage::{run_stage, Anticipation, RunSummary, Stage};
pub use watch::Watcher;

pub type Result<T, E = RuntimeError> = std::result::Result<T, E>;
