//! The engine end to end over real files: order across many chunks, bounded buffers, the
//! first error in input order, and no output file left behind on error.

use clearance_csvio::{
    Chunk, Columns, CsvError, CsvReader, Input, Options, Output, Processor, RowOutput, Summary,
};
use std::io::Cursor;
use std::sync::{Arc, Mutex};

/// Appends a+b; counts rows in its summary, with the first row seen per chunk, to check order.
struct AddColumns {
    cols: Columns,
}

#[derive(Default, Debug)]
struct Rows {
    count: u64,
    first_rows: Vec<u64>,
}

impl Summary for Rows {
    fn merge(&mut self, later: Rows) {
        self.count += later.count;
        self.first_rows.extend(later.first_rows);
    }
}

impl Processor for AddColumns {
    type Scratch = ();
    type Summary = Rows;
    fn process(
        &self,
        chunk: &Chunk<'_>,
        _: &mut (),
        out: &mut RowOutput,
        summary: &mut Rows,
    ) -> Result<(), CsvError> {
        for (i, line) in chunk.lines().enumerate() {
            let mut v = [0.0; 2];
            line.numbers(&self.cols, &mut v)?;
            if i == 0 {
                summary.first_rows.push(line.row());
            }
            summary.count += 1;
            out.row(&line, |a| {
                a.f64(v[0] + v[1]).int(line.row());
            });
        }
        Ok(())
    }
}

fn options(chunk_bytes: usize) -> Options {
    Options {
        chunk_bytes,
        workers: 2,
        progress: false,
        ..Options::default()
    }
}

/// A writer whose bytes the test can read after the run.
#[derive(Clone, Default)]
struct Shared(Arc<Mutex<Vec<u8>>>);
impl std::io::Write for Shared {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

fn run(text: &str, chunk: usize) -> (Result<Rows, CsvError>, String) {
    let reader =
        CsvReader::open(Input::from_reader("mem.csv", Cursor::new(text.to_string()))).unwrap();
    let p = AddColumns {
        cols: reader.header().columns(&["a", "b"]).unwrap(),
    };
    let sink = Shared::default();
    let r = reader
        .transform(
            Output::to_writer("mem-out", sink.clone()),
            &["sum", "row"],
            &p,
            &options(chunk),
        )
        .map(|r| r.summary);
    let out = String::from_utf8(sink.0.lock().unwrap().clone()).unwrap();
    (r, out)
}

#[test]
fn many_small_chunks_come_out_in_order() {
    let mut text = String::from("id,a,b\n");
    let mut expected = String::from("id,a,b,sum,row\n");
    for i in 0..20_000u64 {
        text.push_str(&format!("\"r,{i}\",{i},0.5\n"));
        expected.push_str(&format!("\"r,{i}\",{i},0.5,{},{}\n", i as f64 + 0.5, i + 2));
    }
    for chunk in [1, 100, 4096, 1 << 20] {
        let (r, out) = run(&text, chunk);
        let rows = r.unwrap();
        assert_eq!(rows.count, 20_000);
        assert!(rows.first_rows.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(out, expected, "chunk size {chunk}");
    }
}

#[test]
fn crlf_missing_final_newline_and_blank_lines() {
    let (r, out) = run("a,b\r\n1,2\r\n\r\n3,4", 3);
    assert_eq!(r.unwrap().count, 2);
    assert_eq!(out, "a,b,sum,row\n1,2,3.0,2\n3,4,7.0,4\n");
}

#[test]
fn first_error_in_input_order_wins() {
    let mut text = String::from("a,b\n");
    for i in 0..5000 {
        // Two bad rows, far apart; the earlier one must be reported whatever the timing.
        let b = if i == 1234 || i == 4321 { "x" } else { "1" };
        text.push_str(&format!("{i},{b}\n"));
    }
    for _ in 0..5 {
        let (r, _) = run(&text, 512);
        let e = r.unwrap_err();
        assert_eq!(
            e.to_string(),
            "mem.csv, row 1236, column \"b\": \"x\" is not a number"
        );
    }
}

#[test]
fn file_output_is_atomic() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.csv");
    let output = dir.path().join("out.csv");
    let run = |text: &str| {
        std::fs::write(&input, text).unwrap();
        let reader = CsvReader::open(Input::open(Some(&input)).unwrap()).unwrap();
        let p = AddColumns {
            cols: reader.header().columns(&["a", "b"]).unwrap(),
        };
        reader
            .transform(
                Output::create(Some(&output)).unwrap(),
                &["s", "r"],
                &p,
                &options(64),
            )
            .map(|_| ())
    };
    let mut good = String::from("a,b\n");
    for i in 0..100 {
        good.push_str(&format!("{i},1\n"));
    }
    run(&good).unwrap();
    let first = std::fs::read_to_string(&output).unwrap();
    assert_eq!(first.lines().count(), 101);
    // A failing run leaves the previous result untouched and no temporary file behind.
    let bad = format!("{good}1,nan\n");
    let e = run(&bad).unwrap_err().to_string();
    assert!(e.contains("row 102") && e.contains("\"b\""), "{e}");
    assert_eq!(std::fs::read_to_string(&output).unwrap(), first);
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
}

#[test]
fn empty_input_and_header_only() {
    let e = CsvReader::open(Input::from_reader("e.csv", Cursor::new(""))).err();
    assert!(matches!(e, Some(CsvError::NoHeader { .. })));
    let (r, out) = run("a,b", 10);
    assert_eq!(r.unwrap().count, 0);
    assert_eq!(out, "a,b,sum,row\n");
}

#[test]
fn appended_column_must_be_new() {
    let (r, _) = run("a,b,sum\n1,2,3\n", 10);
    assert!(matches!(r, Err(CsvError::AppendedColumnExists { .. })));
}
