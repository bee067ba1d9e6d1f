//! Writes a CSV of uniform-protocol configurations to stdout: `gen_uniform ROWS [SEED]`.

use std::io::{self, BufWriter};

fn main() -> io::Result<()> {
    let mut args = std::env::args().skip(1);
    let usage = "usage: gen_uniform ROWS [SEED]";
    let rows: usize = args.next().and_then(|s| s.parse().ok()).expect(usage);
    let seed: u64 = args.next().map_or(1, |s| s.parse().expect(usage));
    let out = BufWriter::with_capacity(1 << 20, io::stdout().lock());
    clearance_bench_micro::write_csv(out, rows, seed)
}
