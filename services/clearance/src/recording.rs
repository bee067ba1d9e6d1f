//! `clearance recording`: the offline tools over MCAP recordings (docs/recording.md).
//!
//! - `summary FILE... [--json] [--published SUMMARY_JSON]`: topics, message counts, seq ranges
//!   and gaps, time range, alert transitions, and whether the file is complete or was cut short
//!   by a crash; several files (a rotated session, in order) as one; with the supervisor's
//!   summary of the run, the lossless check (exit 1 when a published seq is missing).
//! - `export FILE --topic T -o out.csv`: one topic as CSV for scripting.
//! - `recover FILE -o OUT`: a complete, indexed copy of what a cut-short file holds.
//!
//! A file cut short is read up to its last complete chunk, with a warning; a damaged file (bad
//! chunk CRC, unparsable record) or a file that is not MCAP is an error naming it.

use anyhow::{anyhow, bail, Context, Result};
use clap::{Args as ClapArgs, Subcommand};
use clearance_recording::export::export;
use clearance_recording::recover::recover;
use clearance_recording::summary::{check_published, published_text, summarize_files};
use clearance_recording::Ending;
use std::path::PathBuf;

#[derive(ClapArgs, Debug)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Topics, counts, seq gaps, time range and alert transitions of a recording (several
    /// files: the parts of one session, in order; a gap between two counts).
    Summary {
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// The summary as JSON on stdout.
        #[arg(long)]
        json: bool,
        /// The supervisor's summary of the same run (`clearance-supervisor --summary-json`):
        /// every seq it saw published and the recording lacks is counted (exit 1 if any).
        #[arg(long, value_name = "SUMMARY_JSON")]
        published: Option<PathBuf>,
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
        Command::Summary {
            files,
            json,
            published,
        } => {
            let s = summarize_files(&files)?;
            let checks = match &published {
                Some(p) => {
                    let text = std::fs::read_to_string(p)
                        .with_context(|| format!("read {}", p.display()))?;
                    let sup: serde_json::Value = serde_json::from_str(&text)
                        .with_context(|| format!("{}: not JSON", p.display()))?;
                    Some(check_published(&s, &sup).map_err(|e| anyhow!("{}: {e}", p.display()))?)
                }
                None => None,
            };
            if json {
                let mut v = serde_json::to_value(&s)?;
                if let Some(c) = &checks {
                    v["published"] = serde_json::to_value(c)?;
                }
                println!("{}", serde_json::to_string_pretty(&v)?);
            } else {
                print!("{}", s.to_text());
                if let Some(c) = &checks {
                    print!("{}", published_text(c));
                }
            }
            for f in &s.truncated_files {
                warn_truncated(std::path::Path::new(f), Ending::Truncated);
            }
            if checks.is_some_and(|c| c.iter().any(|c| c.missing() > 0)) {
                std::process::exit(1);
            }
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
