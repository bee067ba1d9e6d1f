//! Throughput of the CSV engine on 200k uniform-protocol rows held in memory: parsing the 18
//! schema columns and writing the rows back (the engine alone), and the whole work of
//! `clearance distance` (parse, batch FK plus distance, format).

use clearance_bench_micro::{csv_header, write_csv};
use clearance_csvio::{
    Chunk, Columns, CsvError, CsvReader, Input, Options, Output, Processor, RowOutput,
};
use clearance_kinematics::{distance_batch, ConfigRow, DistanceRow, Scene};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::io::{self, Cursor};
use std::sync::Arc;
use std::time::Duration;

const ROWS: usize = 200_000;

struct ParseOnly(Columns);

impl Processor for ParseOnly {
    type Scratch = ();
    type Summary = ();
    fn process(
        &self,
        chunk: &Chunk<'_>,
        _: &mut (),
        out: &mut RowOutput,
        _: &mut (),
    ) -> Result<(), CsvError> {
        for line in chunk.lines() {
            let mut v = [0.0; 18];
            line.numbers(&self.0, &mut v)?;
            out.row(&line, |a| {
                a.f64(v[0] + v[17]);
            });
        }
        Ok(())
    }
}

/// The same work as `clearance distance` on the yaw-only schema.
struct Distance(Columns);

#[derive(Default)]
struct Scratch(Vec<ConfigRow>, Vec<DistanceRow>);

impl Processor for Distance {
    type Scratch = Scratch;
    type Summary = ();
    fn process(
        &self,
        chunk: &Chunk<'_>,
        s: &mut Scratch,
        out: &mut RowOutput,
        _: &mut (),
    ) -> Result<(), CsvError> {
        s.0.clear();
        for line in chunk.lines() {
            let mut v = [0.0; 18];
            line.numbers(&self.0, &mut v)?;
            let mut r = ConfigRow {
                base: [v[0], v[1], v[2], v[3]],
                ..ConfigRow::default()
            };
            r.q1.copy_from_slice(&v[4..11]);
            r.q2.copy_from_slice(&v[11..18]);
            s.0.push(r);
        }
        s.1.resize(s.0.len(), DistanceRow::default());
        distance_batch(&Scene::default(), &s.0, &mut s.1);
        for (line, d) in chunk.lines().zip(&s.1) {
            out.row(&line, |a| {
                a.f64(d.axis).f64(d.surface).int(d.link_r1).int(d.link_r2);
            });
        }
        Ok(())
    }
}

fn run<P: Processor>(data: &Arc<Vec<u8>>, make: impl Fn(Columns) -> P, workers: usize) {
    let reader = CsvReader::open(Input::from_reader(
        "bench",
        Cursor::new(ArcBytes(data.clone())),
    ))
    .unwrap();
    let cols = reader
        .header()
        .columns(&csv_header().split(',').collect::<Vec<_>>())
        .unwrap();
    let options = Options {
        workers,
        progress: false,
        ..Options::default()
    };
    reader
        .transform(
            Output::to_writer("sink", io::sink()),
            &["x", "y", "z", "w"],
            &make(cols),
            &options,
        )
        .unwrap();
}

struct ArcBytes(Arc<Vec<u8>>);
impl AsRef<[u8]> for ArcBytes {
    fn as_ref(&self) -> &[u8] {
        &self.0
    }
}

fn csv(c: &mut Criterion) {
    let mut data = Vec::new();
    write_csv(&mut data, ROWS, 7).unwrap();
    let data = Arc::new(data);
    let mut g = c.benchmark_group("csv_200k_rows");
    g.throughput(Throughput::Elements(ROWS as u64));
    g.sample_size(10);
    for workers in [1, 2] {
        g.bench_function(format!("parse_and_pass_through_{workers}_workers"), |b| {
            b.iter(|| run(&data, ParseOnly, workers))
        });
        g.bench_function(format!("distance_{workers}_workers"), |b| {
            b.iter(|| run(&data, Distance, workers))
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(5));
    targets = csv
}
criterion_main!(benches);
