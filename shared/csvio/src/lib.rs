//! A streaming, parallel CSV engine for batch commands: columns are found by name in the
//! header, every row passes through unchanged and the command appends its columns. The input is
//! cut into chunks of whole lines that worker threads process in parallel; results are written
//! in input order; memory stays bounded whatever the input size. Errors name the file, the row
//! (1-based line of the file, the header is row 1), the column and the offending text.
//!
//! ```no_run
//! use clearance_csvio::{Chunk, CsvError, CsvReader, Input, Options, Output, Processor, RowOutput};
//!
//! struct Sum { cols: clearance_csvio::Columns }
//! impl Processor for Sum {
//!     type Scratch = ();
//!     type Summary = ();
//!     fn process(&self, chunk: &Chunk<'_>, _: &mut (), out: &mut RowOutput, _: &mut ())
//!         -> Result<(), CsvError> {
//!         for line in chunk.lines() {
//!             let mut v = [0.0; 2];
//!             line.numbers(&self.cols, &mut v)?;
//!             out.row(&line, |a| { a.f64(v[0] + v[1]); });
//!         }
//!         Ok(())
//!     }
//! }
//!
//! let reader = CsvReader::open(Input::open(Some("in.csv".as_ref()))?)?;
//! let sum = Sum { cols: reader.header().columns(&["a", "b"])? };
//! reader.transform(Output::create(None)?, &["a_plus_b"], &sum, &Options::default())?;
//! # Ok::<(), CsvError>(())
//! ```

mod engine;
mod error;
mod fields;
mod header;
mod io;
mod progress;
mod record;

pub use engine::{CsvReader, Options, Processor, Report, Summary};
pub use error::CsvError;
pub use header::{Columns, Header};
pub use io::{Input, Output};
pub use record::{Appender, Chunk, Line, RowOutput};
