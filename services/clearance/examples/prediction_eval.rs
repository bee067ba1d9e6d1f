//! The measurements of docs/prediction.md: the mock scenarios (and a long random walk) through
//! the exact distance and its rates (the kinematics crate, as the fk and distance stages compute
//! them) and the alert policy (the library the alert stage runs), for several stopping horizons:
//!
//! - lead time of the predictive warning over the plain one (the first sample below the
//!   threshold), per WARNING episode;
//! - false alarms: predictive WARNING episodes in which the axis distance never went below the
//!   threshold; time spent in WARNING;
//! - how far ahead the linear prediction holds: `d + rate x h` against the true `d(t + h)`;
//! - a CSV time series of one scenario for scripts/prediction-plots.py.
//!
//!     cargo run --release -p clearance --example prediction_eval -- OUT_DIR [PLOT_SCENARIO]
//!
//! Scenarios: config/scenarios/{approach,fast_approach,threshold_crossing,sweep,random_walk,
//! random_walk_long}.toml. Writes OUT_DIR/report.md and OUT_DIR/<PLOT_SCENARIO>.csv
//! (default fast_approach).

use clearance_alert::{
    replay, AlertConfig, AlertState, AnalyticalInput, Decision, OfflineSample, RateInput, Reasons,
};
use clearance_kinematics::{BasePose, Scene};
use clearance_scenario::Scenario;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

const SCENARIOS: [&str; 6] = [
    "approach",
    "fast_approach",
    "threshold_crossing",
    "sweep",
    "random_walk",
    "random_walk_long",
];
/// Horizons of the alert trade-off (ms); 0 = the plain warning.
const HORIZONS: [u64; 6] = [0, 50, 100, 160, 250, 400];
/// Look-ahead times of the linear prediction check (ms).
const LOOK_AHEAD: [u64; 7] = [10, 25, 50, 100, 160, 250, 500];

/// One sample: the exact distances and their rates.
#[derive(Clone, Copy)]
struct Sample {
    seq: u64,
    axis: f64,
    surface: f64,
    axis_rate: f64,
    surface_rate: f64,
    valid: bool,
}

fn series(s: &Scenario) -> Vec<Sample> {
    let scene = Scene::default();
    s.run(1)
        .map(|a| {
            let valid = a.is_valid() && a.dq.iter().all(|v| v.is_finite());
            if !valid {
                return Sample {
                    seq: a.seq,
                    axis: f64::NAN,
                    surface: f64::NAN,
                    axis_rate: f64::NAN,
                    surface_rate: f64::NAN,
                    valid: false,
                };
            }
            let r = scene.evaluate_rates(
                &a.q1(),
                a.dq[..7].try_into().unwrap(),
                &a.q2(),
                a.dq[7..14].try_into().unwrap(),
                &BasePose::from(a.bases[1]),
            );
            Sample {
                seq: a.seq,
                axis: r.distance.axis.distance,
                surface: r.distance.surface.distance,
                axis_rate: r.axis_rate,
                surface_rate: r.surface_rate,
                valid: true,
            }
        })
        .collect()
}

/// The policy's final decision of every sample (samples arrive as acquired, 1 ms apart).
fn decide(samples: &[Sample], horizon_ms: u64, period_ns: u64) -> Vec<Decision> {
    let cfg = AlertConfig {
        use_neural: false,
        horizon_ms,
        ..AlertConfig::default()
    };
    let offline: Vec<OfflineSample> = samples
        .iter()
        .map(|s| {
            let t = s.seq * period_ns;
            OfflineSample::analytical(AnalyticalInput {
                seq: s.seq,
                t_acquired_ns: t,
                axis_m: s.axis,
                surface_m: s.surface,
                valid: s.valid,
                link_r1: 1,
                link_r2: 1,
            })
            .with_rate(s.valid.then_some(RateInput {
                axis_m_s: s.axis_rate,
                surface_m_s: s.surface_rate,
            }))
        })
        .collect();
    replay(&cfg, &offline).0
}

/// Index ranges [start, end) of the WARNING episodes.
fn episodes(d: &[Decision]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = None;
    for (i, x) in d.iter().enumerate() {
        match (x.state == AlertState::Warning, start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                out.push((s, i));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        out.push((s, d.len()));
    }
    out
}

struct Outcome {
    episodes: usize,
    real: usize,
    false_alarms: usize,
    leads_ms: Vec<f64>,
    warning_s: f64,
}

fn outcome(samples: &[Sample], d: &[Decision], warn: f64, period_s: f64) -> Outcome {
    let eps = episodes(d);
    let mut o = Outcome {
        episodes: eps.len(),
        real: 0,
        false_alarms: 0,
        leads_ms: Vec::new(),
        warning_s: d.iter().filter(|x| x.state == AlertState::Warning).count() as f64 * period_s,
    };
    for &(a, b) in &eps {
        match (a..b).find(|&i| samples[i].valid && samples[i].axis < warn) {
            Some(first_below) => {
                o.real += 1;
                o.leads_ms
                    .push((first_below - a) as f64 * period_s * 1000.0);
            }
            None => o.false_alarms += 1,
        }
    }
    o
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let out = PathBuf::from(args.get(1).map_or("/tmp/prediction", |s| s.as_str()));
    let plot = args
        .get(2)
        .map_or("fast_approach", |s| s.as_str())
        .to_owned();
    std::fs::create_dir_all(&out)?;
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/scenarios");
    let warn = AlertConfig::default().warn_axis_m;
    let mut report = String::new();
    writeln!(
        report,
        "| scenario | horizon ms | WARNING episodes | with a real approach | false alarms | lead ms (min / median / max) | time in WARNING s |"
    )?;
    writeln!(report, "|---|---|---|---|---|---|---|")?;
    let mut accuracy: Vec<Vec<(f64, f64)>> = vec![Vec::new(); LOOK_AHEAD.len()];
    for name in SCENARIOS {
        let scenario = Scenario::load(&root.join(format!("{name}.toml")))?;
        let period_s = 1.0 / scenario.rate_hz;
        let period_ns = (period_s * 1e9).round() as u64;
        let samples = series(&scenario);
        for h in HORIZONS {
            let d = decide(&samples, h, period_ns);
            let mut o = outcome(&samples, &d, warn, period_s);
            let (min, med, max) = (
                quantile(&mut o.leads_ms, 0.0),
                quantile(&mut o.leads_ms, 0.5),
                quantile(&mut o.leads_ms, 1.0),
            );
            writeln!(
                report,
                "| {name} | {} | {} | {} | {} | {} | {:.1} |",
                if h == 0 {
                    "0 (plain)".into()
                } else {
                    h.to_string()
                },
                o.episodes,
                o.real,
                o.false_alarms,
                if o.leads_ms.is_empty() {
                    "-".into()
                } else {
                    format!("{min:.0} / {med:.0} / {max:.0}")
                },
                o.warning_s
            )?;
            if name == plot && h == 160 {
                let plain = decide(&samples, 0, period_ns);
                write_series(&out.join(format!("{name}.csv")), &samples, &plain, &d, h)?;
            }
        }
        // The linear prediction against the true future distance, where the arms are within
        // 0.5 m and closing (where a prediction matters).
        let step = (scenario.rate_hz / 1000.0).round().max(1.0) as usize;
        for (k, &h) in LOOK_AHEAD.iter().enumerate() {
            let n = h as usize * step;
            for i in 0..samples.len().saturating_sub(n) {
                let (s, f) = (samples[i], samples[i + n]);
                if s.valid && f.valid && s.axis < 0.5 && s.axis_rate < 0.0 {
                    let predicted = (s.axis + s.axis_rate * h as f64 / 1000.0).max(0.0);
                    accuracy[k].push((predicted - f.axis, s.axis - f.axis));
                }
            }
        }
    }
    writeln!(report)?;
    writeln!(
        report,
        "| look-ahead ms | samples | median abs error mm | p95 abs error mm | p99 abs error mm | predicted farther than true by > 10 mm | true change median mm |"
    )?;
    writeln!(report, "|---|---|---|---|---|---|---|")?;
    for (k, h) in LOOK_AHEAD.iter().enumerate() {
        let mut abs: Vec<f64> = accuracy[k].iter().map(|e| e.0.abs() * 1000.0).collect();
        let optimistic = accuracy[k].iter().filter(|e| e.0 > 0.010).count();
        let mut change: Vec<f64> = accuracy[k].iter().map(|e| e.1.abs() * 1000.0).collect();
        let n = abs.len();
        writeln!(
            report,
            "| {h} | {n} | {:.2} | {:.2} | {:.2} | {:.2} % | {:.1} |",
            quantile(&mut abs, 0.5),
            quantile(&mut abs, 0.95),
            quantile(&mut abs, 0.99),
            100.0 * optimistic as f64 / n.max(1) as f64,
            quantile(&mut change, 0.5),
        )?;
    }
    std::fs::write(out.join("report.md"), &report)?;
    print!("{report}");
    Ok(())
}

/// seq, time, distance, rate, prediction at the horizon, the true distance a horizon later, and
/// both alert states (0 SAFE, 1 WARNING, 2 FAULT).
fn write_series(
    path: &Path,
    samples: &[Sample],
    plain: &[Decision],
    predictive: &[Decision],
    horizon_ms: u64,
) -> anyhow::Result<()> {
    let mut text = String::from(
        "seq,t_s,axis_m,axis_rate_m_s,predicted_axis_m,true_future_axis_m,state_plain,state_predictive,predicted_below\n",
    );
    let n = horizon_ms as usize;
    for (i, s) in samples.iter().enumerate() {
        let future = samples.get(i + n).map_or(f64::NAN, |f| f.axis);
        let p = predictive[i];
        writeln!(
            text,
            "{},{},{},{},{},{},{},{},{}",
            s.seq,
            s.seq as f64 / 1000.0,
            s.axis,
            s.axis_rate,
            p.prediction.map_or(f64::NAN, |x| x.predicted_axis_m),
            future,
            plain[i].state as u8,
            p.state as u8,
            u8::from(p.active.contains(Reasons::PREDICTED_BELOW)),
        )?;
    }
    std::fs::write(path, text)?;
    Ok(())
}
