//! Writes a CSV of uniform-protocol configurations to stdout: `gen_uniform ROWS [SEED [ARMS]]`
//! (ARMS 3 or 4: `arms_configs`' carts around one table, the N-arm schema).

use std::io::{self, BufWriter};

fn main() -> io::Result<()> {
    let mut args = std::env::args().skip(1);
    let usage = "usage: gen_uniform ROWS [SEED [ARMS]]";
    let rows: usize = args.next().and_then(|s| s.parse().ok()).expect(usage);
    let seed: u64 = args.next().map_or(1, |s| s.parse().expect(usage));
    let arms: usize = args.next().map_or(2, |s| s.parse().expect(usage));
    assert!((2..=4).contains(&arms), "{usage}: ARMS is 2 to 4");
    let out = BufWriter::with_capacity(1 << 20, io::stdout().lock());
    if arms == 2 {
        clearance_bench_micro::write_csv(out, rows, seed)
    } else {
        clearance_bench_micro::write_arms_csv(out, rows, seed, arms)
    }
}
