//! Test-time degradations of chosen channels (thesis section 7.1): noise added to a sensor, a
//! dead sensor, a sensor replaced by noise. Levels are in standardised units (the channel's
//! training-set SD), so one level means the same on every channel; the degraded signal is
//! returned in raw units, ready for any model that standardises its own input.

use crate::dataset::{Dataset, Signal};
use crate::error::{DataError, Result};
use crate::transform::Standardizer;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// A test-time degradation of a modality's standardised channels (the robustness scenarios).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Degradation {
    /// `N`: add N(0, σ).
    Gaussian(f64),
    /// `U`: add U(−a, a).
    Uniform(f64),
    /// `0`: replace by zeros (the training mean in raw units): a dead sensor.
    Zero,
    /// `RN`: replace by N(0, σ).
    ReplaceGaussian(f64),
    /// `RU`: replace by U(−a, a).
    ReplaceUniform(f64),
}

impl Degradation {
    /// Parses a scenario code (`N`, `U`, `0`, `RN`, `RU`) with its level (ignored for `0`).
    pub fn parse(code: &str, level: f64) -> Result<Degradation> {
        Ok(match code {
            "N" => Degradation::Gaussian(level),
            "U" => Degradation::Uniform(level),
            "0" => Degradation::Zero,
            "RN" => Degradation::ReplaceGaussian(level),
            "RU" => Degradation::ReplaceUniform(level),
            other => return Err(DataError::invalid(format!("unknown degradation `{other}`: expected N, U, 0, RN or RU"))),
        })
    }

    /// The value in standardised units that replaces (or is added to) `z`.
    fn apply_one(self, z: f64, rng: &mut impl Rng) -> f64 {
        let gauss = |rng: &mut _| standard_normal(rng);
        match self {
            Degradation::Gaussian(s) => z + s * gauss(rng),
            Degradation::Uniform(a) => z + uniform(rng, a),
            Degradation::Zero => 0.0,
            Degradation::ReplaceGaussian(s) => s * gauss(rng),
            Degradation::ReplaceUniform(a) => uniform(rng, a),
        }
    }

    /// Degrades `channels` of `signal` (raw units) in place.
    pub fn apply(self, signal: &mut Signal, channels: &[usize], scale: &Standardizer, rng: &mut impl Rng) {
        let c = signal.channels;
        for row in signal.data.chunks_mut(c) {
            for &ch in channels {
                let (m, s) = (scale.mean[ch] as f64, scale.std[ch] as f64);
                let z = (row[ch] as f64 - m) / s;
                row[ch] = (self.apply_one(z, rng) * s + m) as f32;
            }
        }
    }

    /// A degraded copy of `ds`: every sample's `channels`, with an RNG seeded from `seed`
    /// (the same seed gives the same degraded set).
    pub fn apply_dataset(self, ds: &Dataset, channels: &[usize], scale: &Standardizer, seed: u64) -> Result<Dataset> {
        if let Some(&bad) = channels.iter().find(|&&ch| ch >= ds.n_channels() || ch >= scale.mean.len()) {
            return Err(DataError::invalid(format!("degradation: channel index {bad} is out of range ({} channels)", ds.n_channels())));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut out = ds.clone();
        for s in &mut out.samples {
            self.apply(&mut s.signal, channels, scale, &mut rng);
        }
        Ok(out)
    }
}

/// A heavier payload (thesis fig. 6.5): the foot presses harder along gravity, the torques stay.
/// The force sensor turns with the leg, which swings in the sensor's x-z plane from
/// `swing_deg.0` to `swing_deg.1` from the ground normal over the stance (linearly over the
/// sample's time steps), so gravity seen by the sensor points along (sin θ, 0, cos θ), with x
/// forward and z along the leg. The bias at extra mass `extra` (0 = the original mass, 2 = three
/// times) is `extra × weight` along that direction, `weight` being the nominal load: the norm of
/// the training-set mean force. Each axis takes the sign of the nominal mean force on it, so the
/// extra load adds to the reading the robot's own weight already produces.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Payload {
    /// Force channels, in sensor axis order x, y, z.
    pub force: [usize; 3],
    /// Leg angle from the ground normal at the first and at the last time step, degrees.
    pub swing_deg: (f64, f64),
    /// Nominal load magnitude in raw units.
    pub weight: f64,
    /// Sign of the nominal load on the x and z axes.
    pub sign: (f64, f64),
}

impl Payload {
    /// The geometry for `force` channels, with the nominal load taken from the training
    /// standardiser's means.
    pub fn new(force: [usize; 3], swing_deg: (f64, f64), scale: &Standardizer) -> Result<Payload> {
        if let Some(&bad) = force.iter().find(|&&c| c >= scale.mean.len()) {
            return Err(DataError::invalid(format!("payload: force channel index {bad} is out of range ({} channels)", scale.mean.len())));
        }
        if !(swing_deg.0.is_finite() && swing_deg.1.is_finite()) {
            return Err(DataError::invalid("payload: the swing angles must be finite degrees"));
        }
        let m = force.map(|c| scale.mean[c] as f64);
        let weight = (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt();
        let sign = |v: f64| if v < 0.0 { -1.0 } else { 1.0 };
        Ok(Payload { force, swing_deg, weight, sign: (sign(m[0]), sign(m[2])) })
    }

    /// The bias (raw units, x, y, z) at step `t` of a sample of `n` steps, for `extra` masses.
    pub fn bias(&self, t: usize, n: usize, extra: f64) -> [f64; 3] {
        let frac = if n > 1 { t as f64 / (n - 1) as f64 } else { 0.0 };
        let theta = (self.swing_deg.0 + (self.swing_deg.1 - self.swing_deg.0) * frac).to_radians();
        let f = extra * self.weight;
        [f * self.sign.0 * theta.sin(), 0.0, f * self.sign.1 * theta.cos()]
    }

    /// A copy of `ds` with the payload bias on the force channels.
    pub fn apply_dataset(&self, ds: &Dataset, extra: f64) -> Result<Dataset> {
        if let Some(&bad) = self.force.iter().find(|&&c| c >= ds.n_channels()) {
            return Err(DataError::invalid(format!("payload: force channel index {bad} is out of range ({} channels)", ds.n_channels())));
        }
        let mut out = ds.clone();
        for s in &mut out.samples {
            let (n, c) = (s.signal.len(), s.signal.channels);
            for (t, row) in s.signal.data.chunks_mut(c).enumerate() {
                let b = self.bias(t, n, extra);
                for (axis, &ch) in self.force.iter().enumerate() {
                    row[ch] = (row[ch] as f64 + b[axis]) as f32;
                }
            }
        }
        Ok(out)
    }
}

fn uniform(rng: &mut impl Rng, a: f64) -> f64 {
    if a > 0.0 {
        rng.random_range(-a..=a)
    } else {
        0.0
    }
}

/// Box-Muller standard normal.
pub fn standard_normal(rng: &mut impl Rng) -> f64 {
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::{Sample, Target, TaskKind};

    fn dataset(n: usize, t: usize) -> Dataset {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let samples = (0..n)
            .map(|i| Sample {
                signal: Signal::new((0..t * 3).map(|k| (k % 3) as f32 * 10.0 + rng.random_range(-1.0..1.0)).collect(), 3),
                target: Target::Class(i % 2),
                group: None,
                partition: None,
                streams: Vec::new(),
            })
            .collect();
        Dataset {
            name: "d".into(),
            samples,
            channel_names: vec!["a".into(), "b".into(), "c".into()],
            modalities: vec![],
            class_names: vec!["x".into(), "y".into()],
            task: TaskKind::Classification,
            streams: Vec::new(),
            rate_hz: None,
        }
    }

    /// Mean and variance of the standardised change on `ch`, over all samples.
    fn delta_stats(a: &Dataset, b: &Dataset, ch: usize, s: &Standardizer, replace: bool) -> (f64, f64, f64, f64) {
        let v: Vec<f64> = a
            .samples
            .iter()
            .zip(&b.samples)
            .flat_map(|(x, y)| {
                (0..x.signal.len()).map(move |t| {
                    let after = (y.signal.at(t, ch) as f64 - s.mean[ch] as f64) / s.std[ch] as f64;
                    let before = (x.signal.at(t, ch) as f64 - s.mean[ch] as f64) / s.std[ch] as f64;
                    if replace {
                        after
                    } else {
                        after - before
                    }
                })
            })
            .collect();
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        let (lo, hi) = v.iter().fold((f64::MAX, f64::MIN), |(l, h), &x| (l.min(x), h.max(x)));
        (mean, var, lo, hi)
    }

    #[test]
    fn each_degradation_changes_only_the_chosen_channels_with_the_stated_distribution() {
        let ds = dataset(200, 50);
        let s = Standardizer::fit(&ds);
        let cases = [
            (Degradation::Gaussian(0.7), false, 0.49, None),
            (Degradation::Uniform(0.5), false, 0.25 / 3.0, Some(0.5)),
            (Degradation::ReplaceGaussian(0.7), true, 0.49, None),
            (Degradation::ReplaceUniform(0.5), true, 0.25 / 3.0, Some(0.5)),
        ];
        for (d, replace, var_expected, bound) in cases {
            let out = d.apply_dataset(&ds, &[1], &s, 9).unwrap();
            for (a, b) in ds.samples.iter().zip(&out.samples) {
                for t in 0..a.signal.len() {
                    assert_eq!(a.signal.at(t, 0), b.signal.at(t, 0), "{d:?} touched channel 0");
                    assert_eq!(a.signal.at(t, 2), b.signal.at(t, 2), "{d:?} touched channel 2");
                }
            }
            let (mean, var, lo, hi) = delta_stats(&ds, &out, 1, &s, replace);
            // 10,000 draws: SE of the mean ≈ 0.007 (σ 0.7); of the variance ≈ 1.4 %.
            assert!(mean.abs() < 0.03, "{d:?}: mean {mean}");
            assert!((var / var_expected - 1.0).abs() < 0.06, "{d:?}: variance {var}, expected {var_expected}");
            if let Some(a) = bound {
                assert!(lo >= -a - 1e-4 && hi <= a + 1e-4, "{d:?}: range [{lo}, {hi}] outside ±{a}");
                assert!(lo < -0.95 * a && hi > 0.95 * a, "{d:?}: range [{lo}, {hi}] does not fill ±{a}");
            }
        }
    }

    #[test]
    fn zeroing_sets_the_standardised_channel_to_exactly_zero() {
        let ds = dataset(20, 30);
        let s = Standardizer::fit(&ds);
        let out = Degradation::Zero.apply_dataset(&ds, &[0, 2], &s, 1).unwrap();
        for smp in &out.samples {
            for t in 0..smp.signal.len() {
                assert_eq!(smp.signal.at(t, 0), s.mean[0]);
                assert_eq!(smp.signal.at(t, 2), s.mean[2]);
            }
        }
        assert_eq!(out.samples[0].signal.at(0, 1), ds.samples[0].signal.at(0, 1));
    }

    #[test]
    fn same_seed_same_degradation_and_bad_channel_is_an_error() {
        let ds = dataset(5, 10);
        let s = Standardizer::fit(&ds);
        let a = Degradation::Gaussian(1.0).apply_dataset(&ds, &[0], &s, 4).unwrap();
        let b = Degradation::Gaussian(1.0).apply_dataset(&ds, &[0], &s, 4).unwrap();
        assert_eq!(a.samples[3].signal, b.samples[3].signal);
        let e = Degradation::Zero.apply_dataset(&ds, &[3], &s, 4).unwrap_err().to_string();
        assert!(e.contains("channel index 3"), "{e}");
    }

    #[test]
    fn payload_bias_follows_gravity_in_the_swinging_sensor_frame() {
        // Channels: fx, fy, fz, one torque; nominal mean force (1, 0, -2) → weight √5.
        let samples = (0..4)
            .map(|i| Sample {
                signal: Signal::new((0..10).flat_map(|_| [1.0f32, 0.0, -2.0, 0.5 * i as f32]).collect(), 4),
                target: Target::Class(i % 2),
                group: None,
                partition: None,
                streams: Vec::new(),
            })
            .collect();
        let ds = Dataset {
            name: "p".into(),
            samples,
            channel_names: vec!["fx".into(), "fy".into(), "fz".into(), "tx".into()],
            modalities: vec![],
            class_names: vec!["x".into(), "y".into()],
            task: TaskKind::Classification,
            streams: Vec::new(),
            rate_hz: None,
        };
        let s = Standardizer::fit(&ds);
        let p = Payload::new([0, 1, 2], (60.0, 15.0), &s).unwrap();
        assert!((p.weight - 5f64.sqrt()).abs() < 1e-6);
        let out = p.apply_dataset(&ds, 2.0).unwrap();
        for (a, b) in ds.samples.iter().zip(&out.samples) {
            for t in 0..10 {
                let d: Vec<f64> = (0..3).map(|c| b.signal.at(t, c) as f64 - a.signal.at(t, c) as f64).collect();
                // Magnitude: twice the nominal load; direction: θ from the leg axis, x forward
                // (the sign of the mean fx, +) and z with the sign of the mean fz (−).
                let norm = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                assert!((norm - 2.0 * 5f64.sqrt()).abs() < 1e-4, "step {t}: |bias| {norm}");
                let theta = 60.0 - 45.0 * t as f64 / 9.0;
                assert!((d[0].atan2(-d[2]).to_degrees() - theta).abs() < 1e-3, "step {t}: angle");
                assert!(d[0] > 0.0 && d[2] < 0.0 && d[1] == 0.0);
                // The torque channel is untouched.
                assert_eq!(a.signal.at(t, 3), b.signal.at(t, 3));
            }
        }
        // No extra mass: the data is unchanged; a bad channel is an error.
        assert_eq!(p.apply_dataset(&ds, 0.0).unwrap().samples[2].signal, ds.samples[2].signal);
        assert!(Payload::new([0, 1, 7], (60.0, 15.0), &s).unwrap_err().to_string().contains("index 7"));
    }
}
