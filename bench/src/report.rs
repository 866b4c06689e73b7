//! Percentile rows, printed as a table and kept for JSON.

use hdrhistogram::Histogram;
use serde::Serialize;

/// A latency histogram in nanoseconds, 1 ns to 10 s, 3 significant digits.
pub fn histogram() -> Histogram<u64> {
    let mut h =
        Histogram::new_with_bounds(1, 10_000_000_000, 3).expect("constant bounds are valid");
    h.auto(false);
    h
}

/// One measured case.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    pub case: String,
    pub samples: u64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
    /// Deadline misses per 10^6 cycles, where the case has a deadline.
    pub misses_per_million: Option<f64>,
}

impl Row {
    pub fn from_histogram(
        case: impl Into<String>,
        h: &Histogram<u64>,
        misses: Option<u64>,
    ) -> Self {
        let us = |ns: u64| ns as f64 / 1000.0;
        let samples = h.len();
        Self {
            case: case.into(),
            samples,
            p50_us: us(h.value_at_quantile(0.5)),
            p99_us: us(h.value_at_quantile(0.99)),
            p999_us: us(h.value_at_quantile(0.999)),
            max_us: us(h.max()),
            misses_per_million: misses.map(|m| m as f64 * 1e6 / samples.max(1) as f64),
        }
    }
}

pub fn print_header() {
    println!(
        "{:<52} {:>9} {:>9} {:>9} {:>9} {:>10} {:>12}",
        "case", "samples", "p50 µs", "p99 µs", "p99.9 µs", "max µs", "miss/1e6"
    );
}

pub fn print_row(row: &Row) {
    let misses = row
        .misses_per_million
        .map_or_else(|| "-".to_owned(), |m| format!("{m:.0}"));
    println!(
        "{:<52} {:>9} {:>9.1} {:>9.1} {:>9.1} {:>10.1} {:>12}",
        row.case, row.samples, row.p50_us, row.p99_us, row.p999_us, row.max_us, misses
    );
}

/// The load average, so a reader can tell a busy machine's figures from an idle one's.
pub fn machine_load() -> String {
    match std::fs::read_to_string("/proc/loadavg") {
        Ok(text) => format!(
            "load average (1, 5, 15 min): {}",
            text.split_whitespace()
                .take(3)
                .collect::<Vec<_>>()
                .join(" ")
        ),
        Err(_) => "load average unknown".to_owned(),
    }
}
