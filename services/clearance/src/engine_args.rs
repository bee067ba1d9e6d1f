//! Options shared by every CSV command: input, output, threads, progress bar.

use clearance_csvio::{CsvReader, Input, Options, Output, Report};
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct IoArgs {
    /// Input CSV file; `-` or absent: standard input.
    #[arg(short, long, value_name = "FILE")]
    pub input: Option<PathBuf>,
    /// Output CSV file, replaced only when the command succeeds; `-` or absent: standard output.
    #[arg(short, long, value_name = "FILE")]
    pub output: Option<PathBuf>,
    /// Worker threads (default: one per core).
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// Never draw the progress bar (it is drawn only for files of 16 MiB or more on a terminal).
    #[arg(long)]
    pub no_progress: bool,
}

impl IoArgs {
    pub fn open(&self) -> anyhow::Result<(CsvReader, Output, Options)> {
        let reader = CsvReader::open(Input::open(self.input.as_deref())?)?;
        let output = Output::create(self.output.as_deref())?;
        let mut options = Options {
            progress: !self.no_progress,
            ..Options::default()
        };
        if let Some(n) = self.threads {
            anyhow::ensure!(n > 0, "--threads must be at least 1");
            options.workers = n;
        }
        Ok((reader, output, options))
    }
}

/// Logs the size and speed of a finished run (info level).
pub fn log_report<S>(report: &Report<S>, started: Instant) {
    let secs = started.elapsed().as_secs_f64();
    tracing::info!(
        "{} rows, {:.1} MB in {:.3} s ({:.0} rows/s)",
        report.lines,
        report.bytes as f64 / 1e6,
        secs,
        report.lines as f64 / secs.max(1e-9)
    );
}
