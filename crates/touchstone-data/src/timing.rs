//! Every latency figure Touchstone reports is timed here, one way: wall-clock microseconds per
//! call, summarised as the median and the 99th percentile.

use crate::metrics::median_p99;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Median and p99 of single-call times, in µs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Latency {
    /// Median, µs.
    pub median: f64,
    /// 99th percentile, µs.
    pub p99: f64,
}

impl Latency {
    /// Not measured (e.g. no calls were asked for): both figures NaN, written as `null` in JSON.
    pub const UNMEASURED: Latency = Latency { median: f64::NAN, p99: f64::NAN };

    /// The summary of call times in µs (the slice is sorted in place).
    pub fn of(times_us: &mut [f64]) -> Latency {
        let (median, p99) = median_p99(times_us);
        Latency { median, p99 }
    }

    /// The median over several measurements (e.g. folds) of each one's median and p99.
    pub fn median_of(all: impl Iterator<Item = Latency>) -> Latency {
        let (mut med, mut p99): (Vec<f64>, Vec<f64>) = all.map(|l| (l.median, l.p99)).unzip();
        Latency { median: median_p99(&mut med).0, p99: median_p99(&mut p99).0 }
    }
}

/// Times `calls` calls of `call` after `warmup` untimed ones.
pub fn time_calls(calls: usize, warmup: usize, mut call: impl FnMut()) -> Latency {
    for _ in 0..warmup {
        call();
    }
    let mut times = Vec::with_capacity(calls);
    for _ in 0..calls {
        let start = Instant::now();
        call();
        times.push(start.elapsed().as_secs_f64() * 1e6);
    }
    Latency::of(&mut times)
}

/// Times as many calls of a fallible `call` as fit in about `budget_s` seconds (judged from one
/// untimed first call), at least `min` and at most `max`.
pub fn time_within<E>(budget_s: f64, min: usize, max: usize, mut call: impl FnMut() -> Result<(), E>) -> Result<Latency, E> {
    let t0 = Instant::now();
    call()?;
    let first = t0.elapsed().as_secs_f64();
    let calls = ((budget_s / first.max(1e-6)) as usize).clamp(min, max);
    let mut times = Vec::with_capacity(calls);
    for _ in 0..calls {
        let t = Instant::now();
        call()?;
        times.push(t.elapsed().as_secs_f64() * 1e6);
    }
    Ok(Latency::of(&mut times))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_is_median_and_p99() {
        let mut t: Vec<f64> = (1..=100).map(f64::from).rev().collect();
        assert_eq!(Latency::of(&mut t), Latency { median: 50.5, p99: 99.0 });
        let folds = [Latency { median: 1.0, p99: 5.0 }, Latency { median: 3.0, p99: 9.0 }, Latency { median: 2.0, p99: 7.0 }];
        assert_eq!(Latency::median_of(folds.into_iter()), Latency { median: 2.0, p99: 7.0 });
    }

    #[test]
    fn time_within_respects_its_bounds() {
        let mut n = 0;
        time_within::<()>(0.0, 20, 30, || {
            n += 1;
            Ok(())
        })
        .unwrap();
        assert_eq!(n, 21, "one untimed call, then the minimum");
    }
}
