//! Times single-sample inference of a model in tract, the way the infer stage calls it:
//! `tract-latency MODEL FEATURES.json ITERATIONS` prints one JSON line with median and p99 of
//! the network alone (`predict_encoded`) and of encoding + network (`predict`).
//! FEATURES.json is the parity fixture next to the model (raw inputs and their features).
//! It runs with the infer stage's allocator (mimalloc).

use anyhow::Context;
use clearance_neural::encoding::{split_row, RAW_COLUMNS};
use clearance_neural::Model;
use std::time::Instant;

// The infer stage's allocator (see services/infer/src/main.rs).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn percentile(sorted: &[f64], q: f64) -> f64 {
    sorted[((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len()) - 1]
}

fn time_each(
    iterations: usize,
    f: impl FnMut(usize) -> anyhow::Result<f64>,
) -> anyhow::Result<(f64, f64, f64)> {
    time_each_paced(iterations, None, f)
}

/// `pause`: sleep this long before each timed call, as the infer stage sleeps between samples
/// at 1 kHz (the caches and the core go cold meanwhile).
fn time_each_paced(
    iterations: usize,
    pause: Option<std::time::Duration>,
    f: impl FnMut(usize) -> anyhow::Result<f64>,
) -> anyhow::Result<(f64, f64, f64)> {
    time_each_warmed(iterations, pause, None, f)
}

/// As `time_each_paced`, with an untimed warm-up call `warm_before` ahead of each timed one.
fn time_each_warmed(
    iterations: usize,
    pause: Option<std::time::Duration>,
    warm_before: Option<std::time::Duration>,
    mut f: impl FnMut(usize) -> anyhow::Result<f64>,
) -> anyhow::Result<(f64, f64, f64)> {
    let mut checksum = 0.0;
    for i in 0..iterations / 10 {
        checksum += f(i)?; // warm-up
    }
    let mut us = Vec::with_capacity(iterations);
    for i in 0..iterations {
        if let Some(p) = pause {
            std::thread::sleep(p);
        }
        if let Some(w) = warm_before {
            checksum += f(i + 1)?;
            std::thread::sleep(w);
        }
        let t = Instant::now();
        checksum += f(i)?;
        us.push(t.elapsed().as_secs_f64() * 1e6);
    }
    us.sort_by(f64::total_cmp);
    Ok((percentile(&us, 0.5), percentile(&us, 0.99), checksum))
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    anyhow::ensure!(
        args.len() == 4,
        "usage: tract-latency MODEL FIXTURE.json ITERATIONS"
    );
    let model = Model::load(&args[1])?;
    let text = std::fs::read_to_string(&args[2]).with_context(|| args[2].clone())?;
    let fixture: serde_json::Value = serde_json::from_str(&text)?;
    let iterations: usize = args[3].parse().context("ITERATIONS")?;
    let numbers = |key: &str| -> Vec<Vec<f64>> {
        fixture[key]
            .as_array()
            .map(|rows| {
                rows.iter()
                    .map(|r| {
                        r.as_array()
                            .into_iter()
                            .flatten()
                            .filter_map(|x| x.as_f64())
                            .collect()
                    })
                    .collect()
            })
            .unwrap_or_default()
    };
    let features: Vec<Vec<f32>> = numbers("features")
        .into_iter()
        .map(|r| r.into_iter().map(|x| x as f32).collect())
        .collect();
    let raw: Vec<[f64; RAW_COLUMNS]> = numbers("inputs")
        .into_iter()
        .map(|r| {
            r.try_into()
                .map_err(|_| anyhow::anyhow!("fixture input row is not {RAW_COLUMNS} numbers"))
        })
        .collect::<Result<_, _>>()?;
    anyhow::ensure!(
        !features.is_empty() && features.len() == raw.len(),
        "fixture has no rows"
    );
    let (net_p50, net_p99, _) = time_each(iterations, |i| {
        Ok(model.predict_encoded(&features[i % features.len()])?)
    })?;
    let (full_p50, full_p99, _) = time_each(iterations, |i| {
        let (base, q1, q2) = split_row(&raw[i % raw.len()]);
        Ok(model.predict(&q1, &q2, &base)?)
    })?;
    // As in the pipeline: one call per millisecond, the thread asleep in between.
    let paced_n = iterations.min(3000);
    let (paced_p50, paced_p99, _) =
        time_each_paced(paced_n, Some(std::time::Duration::from_micros(900)), |i| {
            let (base, q1, q2) = split_row(&raw[i % raw.len()]);
            Ok(model.predict(&q1, &q2, &base)?)
        })?;
    let (warm_p50, warm_p99, _) = time_each_warmed(
        paced_n,
        Some(std::time::Duration::from_micros(700)),
        Some(std::time::Duration::from_micros(200)),
        |i| {
            let (base, q1, q2) = split_row(&raw[i % raw.len()]);
            Ok(model.predict(&q1, &q2, &base)?)
        },
    )?;
    println!(
        "{}",
        serde_json::json!({
            "paced_1khz_warmed_200us_before_median_us": warm_p50,
            "paced_1khz_warmed_200us_before_p99_us": warm_p99,
            "runtime": "tract", "model": model.signature().id, "iterations": iterations,
            "network_median_us": net_p50, "network_p99_us": net_p99,
            "encode_and_network_median_us": full_p50, "encode_and_network_p99_us": full_p99,
            "paced_1khz_encode_and_network_median_us": paced_p50,
            "paced_1khz_encode_and_network_p99_us": paced_p99,
        })
    );
    Ok(())
}
