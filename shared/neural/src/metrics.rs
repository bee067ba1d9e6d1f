//! Regression and warning metrics of predicted against true distances (`clearance eval`).

use serde::Serialize;

/// Confusion counts and rates of the rule "warn when the prediction is below `warn_below_m`"
/// against the truth "the true distance is below `true_below_m`".
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Warning {
    pub true_below_m: f64,
    pub warn_below_m: f64,
    pub tp: usize,
    pub fp: usize,
    pub fn_: usize,
    pub tn: usize,
    pub recall: f64,
    pub precision: f64,
    pub specificity: f64,
    pub f1: f64,
}

impl Warning {
    pub fn of(pred: &[f64], truth: &[f64], true_below_m: f64, warn_below_m: f64) -> Warning {
        let (mut tp, mut fp, mut fn_, mut tn) = (0, 0, 0, 0);
        for (&p, &t) in pred.iter().zip(truth) {
            match (t < true_below_m, p < warn_below_m) {
                (true, true) => tp += 1,
                (false, true) => fp += 1,
                (true, false) => fn_ += 1,
                (false, false) => tn += 1,
            }
        }
        let ratio = |a: usize, b: usize| {
            if b == 0 {
                f64::NAN
            } else {
                a as f64 / b as f64
            }
        };
        let recall = ratio(tp, tp + fn_);
        let precision = ratio(tp, tp + fp);
        Warning {
            true_below_m,
            warn_below_m,
            tp,
            fp,
            fn_,
            tn,
            recall,
            precision,
            specificity: ratio(tn, tn + fp),
            f1: 2.0 * precision * recall / (precision + recall),
        }
    }
}

/// Error statistics of one band of true distances.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Band {
    pub label: String,
    pub count: usize,
    pub mae_mm: f64,
    pub rmse_mm: f64,
    pub bias_mm: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Report {
    pub rows: usize,
    pub r2: f64,
    pub rmse_mm: f64,
    pub mae_mm: f64,
    pub bias_mm: f64,
    pub median_error_mm: f64,
    pub abs_error_p95_mm: f64,
    pub abs_error_p99_mm: f64,
    pub bands: Vec<Band>,
    pub at_paper_threshold: Warning,
    pub at_safety_threshold: Warning,
}

/// The coefficient of determination.
pub fn r2(pred: &[f64], truth: &[f64]) -> f64 {
    let mean = truth.iter().sum::<f64>() / truth.len() as f64;
    let ss_res: f64 = pred.iter().zip(truth).map(|(p, t)| (p - t).powi(2)).sum();
    let ss_tot: f64 = truth.iter().map(|t| (t - mean).powi(2)).sum();
    1.0 - ss_res / ss_tot
}

/// Value at quantile `q` of sorted data (nearest rank).
fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let k = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[k - 1]
}

fn band(label: &str, pairs: impl Iterator<Item = (f64, f64)>) -> Band {
    let (mut n, mut abs, mut sq, mut sum) = (0usize, 0.0, 0.0, 0.0);
    for (p, t) in pairs {
        let e = p - t;
        n += 1;
        abs += e.abs();
        sq += e * e;
        sum += e;
    }
    let per = |v: f64| if n == 0 { f64::NAN } else { 1e3 * v / n as f64 };
    Band {
        label: label.into(),
        count: n,
        mae_mm: per(abs),
        rmse_mm: if n == 0 {
            f64::NAN
        } else {
            1e3 * (sq / n as f64).sqrt()
        },
        bias_mm: per(sum),
    }
}

impl Report {
    /// Metrics of `pred` against `truth` (metres), with the paper's 0.2 m rule and the model's
    /// safety operating threshold.
    pub fn of(pred: &[f64], truth: &[f64], paper_m: f64, safety_m: f64) -> Report {
        assert_eq!(pred.len(), truth.len(), "one prediction per truth");
        let n = pred.len();
        let errors: Vec<f64> = pred.iter().zip(truth).map(|(p, t)| p - t).collect();
        let mut sorted = errors.clone();
        sorted.sort_by(f64::total_cmp);
        let mut abs: Vec<f64> = errors.iter().map(|e| e.abs()).collect();
        abs.sort_by(f64::total_cmp);
        let pairs = || pred.iter().copied().zip(truth.iter().copied());
        let all = band("all", pairs());
        Report {
            rows: n,
            r2: r2(pred, truth),
            rmse_mm: all.rmse_mm,
            mae_mm: all.mae_mm,
            bias_mm: all.bias_mm,
            median_error_mm: 1e3 * quantile(&sorted, 0.5),
            abs_error_p95_mm: 1e3 * quantile(&abs, 0.95),
            abs_error_p99_mm: 1e3 * quantile(&abs, 0.99),
            bands: vec![
                band("below 0.2 m", pairs().filter(|&(_, t)| t < 0.2)),
                band(
                    "0.2-0.4 m",
                    pairs().filter(|&(_, t)| (0.2..0.4).contains(&t)),
                ),
                band("above 0.4 m", pairs().filter(|&(_, t)| t >= 0.4)),
            ],
            at_paper_threshold: Warning::of(pred, truth, paper_m, paper_m),
            at_safety_threshold: Warning::of(pred, truth, paper_m, safety_m),
        }
    }

    /// A readable table.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let mut line = |k: &str, v: String| s.push_str(&format!("{k:<28} {v}\n"));
        line("rows", self.rows.to_string());
        line("R^2", format!("{:.6}", self.r2));
        line("RMSE", format!("{:.2} mm", self.rmse_mm));
        line("MAE", format!("{:.2} mm", self.mae_mm));
        line("mean bias", format!("{:+.2} mm", self.bias_mm));
        line("median error", format!("{:+.2} mm", self.median_error_mm));
        line(
            "95% of |error| within",
            format!("{:.2} mm", self.abs_error_p95_mm),
        );
        line(
            "99% of |error| within",
            format!("{:.2} mm", self.abs_error_p99_mm),
        );
        for b in &self.bands {
            line(
                &format!("band {}", b.label),
                format!(
                    "n {:>8}  MAE {:7.2} mm  RMSE {:7.2} mm  bias {:+7.2} mm",
                    b.count, b.mae_mm, b.rmse_mm, b.bias_mm
                ),
            );
        }
        for (name, w) in [
            ("warn below paper threshold", &self.at_paper_threshold),
            ("warn below safety threshold", &self.at_safety_threshold),
        ] {
            line(
                name,
                format!(
                    "{:.4} m: TP {} FP {} FN {} TN {}  recall {:.4}  precision {:.4}  specificity {:.4}  F1 {:.4}",
                    w.warn_below_m, w.tp, w.fp, w.fn_, w.tn, w.recall, w.precision, w.specificity, w.f1
                ),
            );
        }
        s
    }
}

/// Smallest warning threshold on the prediction whose recall of true distances below
/// `true_below_m` is at least `recall` (how the safety operating threshold is chosen).
pub fn threshold_for_recall(pred: &[f64], truth: &[f64], true_below_m: f64, recall: f64) -> f64 {
    let mut positives: Vec<f64> = pred
        .iter()
        .zip(truth)
        .filter(|&(_, &t)| t < true_below_m)
        .map(|(&p, _)| p)
        .collect();
    positives.sort_by(f64::total_cmp);
    let k = ((recall * positives.len() as f64).ceil() as usize).clamp(1, positives.len().max(1));
    // Warn strictly below the threshold: step just above the k-th smallest prediction.
    positives.get(k - 1).map_or(f64::NAN, |&p| p + 1e-6)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perfect_prediction() {
        let t = [0.1, 0.3, 0.5, 0.9];
        let r = Report::of(&t, &t, 0.2, 0.25);
        assert_eq!(r.r2, 1.0);
        assert_eq!(r.rmse_mm, 0.0);
        assert_eq!(r.at_paper_threshold.tp, 1);
        assert_eq!(r.at_paper_threshold.tn, 3);
        assert_eq!(r.at_paper_threshold.recall, 1.0);
        assert_eq!(r.bands[0].count, 1);
        assert_eq!(r.bands[1].count, 1);
        assert_eq!(r.bands[2].count, 2);
    }

    #[test]
    fn counts_and_errors_by_hand() {
        let truth = [0.10, 0.15, 0.30, 0.50];
        let pred = [0.12, 0.25, 0.18, 0.50];
        let r = Report::of(&pred, &truth, 0.2, 0.3);
        let w = &r.at_paper_threshold;
        assert_eq!((w.tp, w.fp, w.fn_, w.tn), (1, 1, 1, 1));
        assert_eq!((w.recall, w.precision, w.specificity), (0.5, 0.5, 0.5));
        let s = &r.at_safety_threshold;
        assert_eq!((s.tp, s.fp, s.fn_, s.tn), (2, 1, 0, 1));
        assert!((r.mae_mm - 1e3 * (0.02 + 0.10 + 0.12) / 4.0).abs() < 1e-9);
        assert!((r.bias_mm - 1e3 * (0.02 + 0.10 - 0.12) / 4.0).abs() < 1e-9);
        assert!((r.bands[0].bias_mm - 60.0).abs() < 1e-9);
        assert!(r.table().contains("recall 0.5000"));
    }

    #[test]
    fn threshold_reaches_the_recall() {
        let truth: Vec<f64> = (0..1000).map(|i| i as f64 / 1000.0).collect();
        let pred: Vec<f64> = truth
            .iter()
            .enumerate()
            .map(|(i, t)| t + if i % 2 == 0 { 0.03 } else { -0.03 })
            .collect();
        let th = threshold_for_recall(&pred, &truth, 0.2, 0.999);
        let w = Warning::of(&pred, &truth, 0.2, th);
        assert!(w.recall >= 0.999, "{w:?}");
        assert!(th > 0.2 && th < 0.24, "{th}");
    }
}
