//! Latency histograms (HDR, nanoseconds in, microseconds out) with a budget.

use hdrhistogram::Histogram;
use serde::Serialize;

/// One measured path (a hop, end to end) with its budget.
#[derive(Debug, Clone)]
pub struct Latency {
    pub name: String,
    pub budget_ns: u64,
    pub over_budget: u64,
    hist: Histogram<u64>,
}

/// Percentiles of a [`Latency`] in microseconds, as printed and written to JSON.
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct LatencyReport {
    pub name: String,
    pub count: u64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
    pub budget_us: f64,
    pub over_budget: u64,
}

impl Latency {
    pub fn new(name: impl Into<String>, budget_ns: u64) -> Self {
        Self {
            name: name.into(),
            budget_ns,
            over_budget: 0,
            // 1 ns .. 60 s at 3 significant digits; auto-resize keeps a wild outlier from being lost.
            hist: {
                let mut h = Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("valid bounds");
                h.auto(true);
                h
            },
        }
    }

    /// Records one sample; returns true when it is over budget.
    pub fn record(&mut self, ns: u64) -> bool {
        self.hist.saturating_record(ns.max(1));
        let over = ns > self.budget_ns;
        if over {
            self.over_budget += 1;
        }
        over
    }

    pub fn count(&self) -> u64 {
        self.hist.len()
    }

    pub fn report(&self) -> LatencyReport {
        let us = |ns: u64| ns as f64 / 1000.0;
        let q = |q: f64| {
            if self.hist.is_empty() {
                0.0
            } else {
                us(self.hist.value_at_quantile(q))
            }
        };
        LatencyReport {
            name: self.name.clone(),
            count: self.count(),
            p50_us: q(0.5),
            p99_us: q(0.99),
            p999_us: q(0.999),
            max_us: if self.hist.is_empty() {
                0.0
            } else {
                us(self.hist.max())
            },
            budget_us: us(self.budget_ns),
            over_budget: self.over_budget,
        }
    }
}

impl LatencyReport {
    /// Table header matching [`LatencyReport::row`].
    pub fn header() -> String {
        format!(
            "{:<22} {:>9} {:>9} {:>9} {:>9} {:>10} {:>9} {:>7}",
            "path", "samples", "p50 µs", "p99 µs", "p99.9 µs", "max µs", "budget µs", "over"
        )
    }

    pub fn row(&self) -> String {
        format!(
            "{:<22} {:>9} {:>9.1} {:>9.1} {:>9.1} {:>10.1} {:>9.0} {:>7}",
            self.name,
            self.count,
            self.p50_us,
            self.p99_us,
            self.p999_us,
            self.max_us,
            self.budget_us,
            self.over_budget
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_and_budget() {
        let mut l = Latency::new("hop", 50_000);
        for i in 1..=1000u64 {
            l.record(i * 100); // 0.1 µs .. 100 µs
        }
        let r = l.report();
        assert_eq!(r.count, 1000);
        assert!((r.p50_us - 50.0).abs() < 0.1, "{r:?}");
        assert!((r.p99_us - 99.0).abs() < 0.1, "{r:?}");
        assert!((r.max_us - 100.0).abs() < 0.1, "{r:?}");
        assert_eq!(r.over_budget, 500);
        assert!(r.row().starts_with("hop"));
    }

    #[test]
    fn empty_reports_zeros() {
        let r = Latency::new("x", 1).report();
        assert_eq!((r.count, r.p99_us, r.max_us), (0, 0.0, 0.0));
    }
}
