//! Bounded fuzz run on stable Rust (CI): seeded random mutations of the kept corpora in
//! fuzz/corpus through every decoder. A panic in a decoder fails the test. cargo-fuzz runs the
//! same entry points without a bound (fuzz/README.md).

use clearance_hardware::fuzz_entry;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;

const MUTATIONS_PER_SEED: usize = 20_000;

fn corpus(name: &str) -> Vec<Vec<u8>> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../fuzz/corpus")
        .join(name);
    let mut seeds: Vec<Vec<u8>> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| std::fs::read(e.unwrap().path()).unwrap())
        .collect();
    seeds.sort();
    assert!(!seeds.is_empty(), "empty corpus {}", dir.display());
    seeds
}

/// One random edit: flip, set, insert, delete, truncate, duplicate a slice, or splice
/// "interesting" bytes (lengths, 0xff, field separators).
fn mutate(rng: &mut ChaCha8Rng, data: &mut Vec<u8>) {
    const INTERESTING: [u8; 10] = [0x00, 0xff, 0x7f, 0x80, 0x0a, 0x2c, 0x0d, 0x07, 0xc4, 0xa5];
    let len = data.len();
    match rng.gen_range(0..7) {
        0 if len > 0 => {
            let i = rng.gen_range(0..len);
            data[i] ^= 1 << rng.gen_range(0..8);
        }
        1 if len > 0 => {
            let i = rng.gen_range(0..len);
            data[i] = INTERESTING[rng.gen_range(0..INTERESTING.len())];
        }
        2 => {
            let i = rng.gen_range(0..=len);
            data.insert(i, rng.gen());
        }
        3 if len > 0 => {
            data.remove(rng.gen_range(0..len));
        }
        4 => data.truncate(rng.gen_range(0..=len)),
        5 if len > 1 => {
            let a = rng.gen_range(0..len);
            let b = rng.gen_range(a..len.min(a + 16) + 1).min(len);
            let piece = data[a..b].to_vec();
            let at = rng.gen_range(0..=data.len());
            data.splice(at..at, piece);
        }
        _ => {
            if len > 0 {
                let i = rng.gen_range(0..len);
                data[i] = rng.gen();
            }
        }
    }
}

/// Returns how many mutants the decoder accepted (to show the run explores both sides).
fn run(name: &str, decoder: fn(&[u8]) -> bool, seed: u64) -> (usize, usize) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let seeds = corpus(name);
    for s in &seeds {
        assert!(decoder(s), "{name}: a corpus seed must decode");
    }
    let mut accepted = 0;
    let mut total = 0;
    for s in &seeds {
        let mut data = s.clone();
        for k in 0..MUTATIONS_PER_SEED {
            if k % 50 == 0 {
                data = s.clone();
            }
            for _ in 0..rng.gen_range(1..4) {
                mutate(&mut rng, &mut data);
            }
            accepted += usize::from(decoder(&data));
            total += 1;
        }
    }
    (accepted, total)
}

#[test]
fn fuzz_kortex_frame_decoder_bounded() {
    let (ok, total) = run("kortex_frame", fuzz_entry::kortex_frame, 1);
    assert!(ok > 0 && ok < total, "{ok} of {total}");
}

#[test]
fn fuzz_bx_decoder_bounded() {
    let (ok, total) = run("bx", fuzz_entry::bx, 2);
    assert!(ok < total, "{ok} of {total}");
}

#[test]
fn fuzz_ndi_csv_parser_bounded() {
    let (ok, total) = run("ndi_csv", fuzz_entry::ndi_csv, 3);
    assert!(ok > 0 && ok < total, "{ok} of {total}");
}

#[test]
fn random_bytes_never_panic_any_decoder() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for _ in 0..20_000 {
        let n = rng.gen_range(0..300);
        let data: Vec<u8> = (0..n).map(|_| rng.gen()).collect();
        fuzz_entry::kortex_frame(&data);
        fuzz_entry::bx(&data);
        fuzz_entry::ndi_csv(&data);
    }
}
