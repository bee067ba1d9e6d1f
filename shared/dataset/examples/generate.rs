//! Scratch driver until the CLI subcommand lands: generate ROWS SEED NEAR_SHARE DIR.
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let rows: usize = a[1].parse().unwrap();
    let seed: u64 = a[2].parse().unwrap();
    let protocol = clearance_dataset::Protocol {
        near_share: a[3].parse().unwrap(),
        ..clearance_dataset::Protocol::uniform()
    };
    let t = std::time::Instant::now();
    let enc = [
        clearance_neural::Encoding::FkPoints48,
        clearance_neural::Encoding::FkPoints48Mid49,
        clearance_neural::Encoding::SinCos14Base,
        clearance_neural::Encoding::SinCos8,
    ];
    let d =
        clearance_dataset::generate(&protocol, &Default::default(), rows, seed, &enc, 2, &|_| {})
            .unwrap();
    let s = t.elapsed().as_secs_f64();
    clearance_dataset::write_dataset(std::path::Path::new(&a[4]), &d, &protocol, seed, s).unwrap();
    eprintln!(
        "{rows} rows in {s:.2} s (+ write {:.2} s)",
        t.elapsed().as_secs_f64() - s
    );
}
