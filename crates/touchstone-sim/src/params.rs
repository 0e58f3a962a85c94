//! Randomised parameters: every one is drawn from a documented range, and the table of ranges is
//! stored in the dataset manifest so a dataset says how it was made.

use rand::Rng;
use serde::{Deserialize, Serialize};

/// A closed interval a parameter is drawn from uniformly.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Uniform {
    pub low: f64,
    pub high: f64,
}

impl Uniform {
    pub const fn new(low: f64, high: f64) -> Self {
        Self { low, high }
    }
    pub const fn fixed(v: f64) -> Self {
        Self { low: v, high: v }
    }
    pub fn sample(&self, rng: &mut impl Rng) -> f64 {
        if self.high > self.low {
            rng.random_range(self.low..=self.high)
        } else {
            self.low
        }
    }
    pub fn contains(&self, v: f64) -> bool {
        v >= self.low && v <= self.high
    }
}

/// One row of a generator's parameter table (manifest `[[simulation.parameters]]`).
#[derive(Debug, Clone, Serialize)]
pub struct ParamRange {
    pub name: String,
    pub low: f64,
    pub high: f64,
    pub unit: &'static str,
    pub what: &'static str,
}

impl ParamRange {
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
