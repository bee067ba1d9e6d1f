//! `clearance recording`: the offline tools over MCAP recordings (docs/recording.md).
//!
//! - `summary FILE [--json]`: topics, message counts, seq ranges and gaps, time range, alert
//!   transitions, and whether the file is complete or was cut short by a crash.
//! - `export FILE --topic T -o out.csv`: one topic as CSV for scripting.
//! - `recover FILE -o OUT`: a complete, indexed copy of what a cut-short file holds.
//!
//! A file cut short is read up to its last complete chunk, with a warning; a damaged file (bad
//! chunk CRC, unparsable record) or a file that is not MCAP is an error naming it.

use anyhow::{bail, Result};
use clap::{Args as ClapArgs, Subcommand};
use clearance_record::export::export;
use clearance_record::recover::recover;
use clearance_record::summary::summarize;
use clearance_record::Ending;
use std::path::PathBuf;

#[derive(ClapArgs, Debug)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Topics, counts, seq gaps, time range and alert transitions of a recording.
    Summary {
        file: PathBuf,
        /// The summary as JSON on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Write one topic as CSV: log_time_ns, then the message's fields flattened.
    Export {
        file: PathBuf,
        /// The topic: its full name (clearance/alert) or its last part (alert).
        #[arg(long)]
        topic: String,
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Copy what a recording cut short by a crash holds into a complete, indexed file.
    Recover {
        file: PathBuf,
        #[arg(short, long)]
        output: PathBuf,
    },
}

fn warn_truncated(file: &std::path::Path, ending: Ending) {
    if ending == Ending::Truncated {
        eprintln!("warning: {}: {}", file.display(), ending.describe());
    }
}

pub fn run(args: Args) -> Result<()> {
    match args.command {
        Command::Summary { file, json } => {
            let s = summarize(&file)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&s)?);
            } else {
                print!("{}", s.to_text());
            }
            warn_truncated(
                &file,
                if s.complete {
                    Ending::Complete
                } else {
                    Ending::Truncated
                },
            );
        }
        Command::Export {
            file,
            topic,
            output,
        } => {
            let (rows, ending) = export(&file, &topic, &output)?;
            warn_truncated(&file, ending);
            eprintln!("{}: {rows} rows of {topic}", output.display());
        }
        Command::Recover { file, output } => {
            if output.exists() {
                bail!(
                    "{}: exists; recover never overwrites a file",
                    output.display()
                );
            }
            let (messages, cut) = recover(&file, &output)?;
            eprintln!(
                "{}: {messages} messages recovered from {}{}",
                output.display(),
                file.display(),
                if cut {
                    " (it was cut short)"
                } else {
                    " (it was complete)"
                }
            );
        }
    }
    Ok(())
}
