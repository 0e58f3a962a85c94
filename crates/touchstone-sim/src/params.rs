//! Randomised parameters: every one is drawn from a documented range, and the table of ranges is
//! stored in the dataset manifest so a dataset says how it was made.

use rand::Rng;
use serde::{Deserialize, Serialize};

/// A closed interval a parameter is drawn from uniformly.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Uniform {
    /// Lower end.
    pub low: f64,
    /// Upper end.
    pub high: f64,
}

impl Uniform {
    /// `[low, high]`.
    pub const fn new(low: f64, high: f64) -> Self {
        Self { low, high }
    }
    /// Always `v`.
    pub const fn fixed(v: f64) -> Self {
        Self { low: v, high: v }
    }
    /// A uniform draw from the interval.
    pub fn sample(&self, rng: &mut impl Rng) -> f64 {
        if self.high > self.low {
            rng.random_range(self.low..=self.high)
        } else {
            self.low
        }
    }
    /// `v` lies in the interval.
    pub fn contains(&self, v: f64) -> bool {
        v >= self.low && v <= self.high
    }
}

/// One row of a generator's parameter table (manifest `[[simulation.parameters]]`).
#[derive(Debug, Clone, Serialize)]
pub struct ParamRange {
    /// The parameter's name.
    pub name: String,
    /// Lower end of its range.
    pub low: f64,
    /// Upper end of its range.
    pub high: f64,
    /// Its unit.
    pub unit: &'static str,
    /// What it is.
    pub what: &'static str,
}

impl ParamRange {
    /// A row for `range`.
    pub fn new(name: impl Into<String>, range: Uniform, unit: &'static str, what: &'static str) -> Self {
        Self { name: name.into(), low: range.low, high: range.high, unit, what }
    }
}

/// Standard normal draw (Box-Muller), for sensor noise.
pub fn gaussian(rng: &mut impl Rng) -> f64 {
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}
