//! Latency histograms (HDR, 3 significant digits) and their summaries.

use hdrhistogram::Histogram;
use serde_json::{json, Value};

use crate::BenchError;

/// Longest latency a histogram records, ns (10 s; longer values are clamped to it).
pub const MAX_TRACKABLE_NS: u64 = 10_000_000_000;

/// A histogram for latencies in ns, from 1 ns to [`MAX_TRACKABLE_NS`].
pub fn latency_histogram() -> Result<Histogram<u64>, BenchError> {
    Histogram::new_with_bounds(1, MAX_TRACKABLE_NS, 3)
        .map_err(|e| BenchError::Config(format!("histogram: {e}")))
}

/// Records one latency (clamped to the histogram's range).
#[inline]
pub fn record(h: &mut Histogram<u64>, ns: u64) {
    let _ = h.record(ns.clamp(1, MAX_TRACKABLE_NS));
}

/// The "nines" of the points of the distribution curve: quantile `1 - 10^-x`.
pub fn curve_nines(max_nines: f64) -> Vec<f64> {
    let steps = (max_nines * 20.0).round() as usize;
    (0..=steps).map(|i| i as f64 / 20.0).collect()
}

/// The summary of a latency histogram, in ns: count, min, mean, p50, p90, p99, p99.9, p99.99,
/// max, and the distribution curve `[nines, ns]` up to the quantile that the count resolves.
pub fn summary(h: &Histogram<u64>) -> Value {
    let q = |x: f64| h.value_at_quantile(x);
    let n = h.len().max(1) as f64;
    // Up to the quantile with about ten samples beyond it.
    let max_nines = (n / 10.0).log10().clamp(1.0, 6.0);
    let curve: Vec<Value> = curve_nines(max_nines)
        .into_iter()
        .map(|x| json!([x, q(1.0 - 10f64.powf(-x))]))
        .collect();
    json!({
        "unit": "ns",
        "count": h.len(),
        "min": h.min(),
        "mean": (h.mean() * 10.0).round() / 10.0,
        "p50": q(0.5),
        "p90": q(0.9),
        "p99": q(0.99),
        "p999": q(0.999),
        "p9999": q(0.9999),
        "max": h.max(),
        "curve_nines_ns": curve,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn summary_has_the_percentiles_in_ns() {
        let mut h = latency_histogram().unwrap();
        for v in 1..=1000u64 {
            record(&mut h, v * 1000);
        }
        let s = summary(&h);
        assert_eq!(s["unit"], "ns");
        assert_eq!(s["count"], 1000);
        let p50 = s["p50"].as_u64().unwrap();
        assert!((499_000..=501_000).contains(&p50), "{p50}");
        assert!(s["max"].as_u64().unwrap() >= 999_000);
        assert!(s["curve_nines_ns"].as_array().unwrap().len() > 10);
    }
}
