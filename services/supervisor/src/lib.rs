//! clearance-supervisor: starts the pipeline stages from one TOML file, detects a crash at once
//! (waitpid in a reaper thread), watches every topic with a deadline and every hop and the end-to-end
//! latency against budgets (from the payload stamps), restarts with backoff, publishes Health,
//! cleans stale iceoryx2 resources, stops in order on Ctrl-C / SIGTERM and prints a summary.
//! docs/pipeline.md describes the config and the exit codes ([`exit_code`]). Its decisions are a
//! pure state machine ([`machine`]), moved by the run loop's handlers ([`handlers`]);
//! [`supervisor`] is the IO around them.

pub mod check;
pub mod children;
pub mod config;
pub mod deadline;
pub mod exit_code;
pub mod graph;
pub mod handlers;
pub mod iox;
pub mod janitor;
pub mod latency;
pub mod machine;
pub mod monitor;
pub mod restart;
pub mod stopping;
pub mod summary;
pub mod supervisor;
pub mod waker;

#[cfg(test)]
mod fixtures;

pub use config::SupervisorConfig;
pub use exit_code::ExitCode;
pub use summary::Summary;
