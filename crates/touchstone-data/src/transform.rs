//! Transforms fitted on the training split only and stored with a model.

use crate::dataset::{Dataset, Signal};
use crate::error::{DataError, Result};
use serde::{Deserialize, Serialize};

/// Per-channel standardisation `(x - mean) / std`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Standardizer {
    /// Each channel's training mean.
    pub mean: Vec<f32>,
    /// Each channel's training SD (never zero: a constant channel gets 1).
    pub std: Vec<f32>,
}

impl Standardizer {
    /// Means 0 and SDs 1: gives every value back exactly (`(v - 0) / 1` rounds to `v`), for a
    /// method fitted on the recordings as given.
    pub fn identity(channels: usize) -> Standardizer {
        Standardizer { mean: vec![0.0; channels], std: vec![1.0; channels] }
    }

    /// Fits on every time step of every sample (f64 accumulation, so long recordings stay exact).
    pub fn fit(ds: &Dataset) -> Standardizer {
        Self::fit_signals(ds.samples.iter().map(|s| &s.signal), ds.n_channels())
    }

    /// Fits stream `i` of every sample (a modality at its own rate).
    pub fn fit_stream(ds: &Dataset, i: usize) -> Standardizer {
        Self::fit_signals(ds.samples.iter().filter_map(|s| s.streams.get(i)), ds.streams[i].channel_names.len())
    }

    /// Fits on every time step of `signals`, each of `c` channels.
    pub fn fit_signals<'a>(signals: impl Iterator<Item = &'a Signal>, c: usize) -> Standardizer {
        let mut sum = vec![0f64; c];
        let mut sq = vec![0f64; c];
        let mut n = 0f64;
        for signal in signals {
            for t in 0..signal.len() {
                for (k, &v) in signal.row(t).iter().enumerate() {
                    sum[k] += v as f64;
                    sq[k] += (v as f64) * (v as f64);
                }
                n += 1.0;
            }
        }
        let n = n.max(1.0);
        let mean: Vec<f64> = sum.iter().map(|s| s / n).collect();
        let std = sq
            .iter()
            .zip(&mean)
            .map(|(q, m)| {
                let var = (q / n - m * m).max(0.0);
                // A constant channel carries no information; divide by 1 rather than by 0.
                if var.sqrt() < 1e-8 {
                    1.0
                } else {
                    var.sqrt() as f32
                }
            })
            .collect();
        Standardizer { mean: mean.iter().map(|&m| m as f32).collect(), std }
    }

    /// `signal` standardised; an error if its channel count differs from the fitted one.
    pub fn apply(&self, signal: &Signal) -> Result<Signal> {
        if signal.channels != self.mean.len() {
            return Err(DataError::invalid(format!("signal has {} channels, the standardiser was fitted on {}", signal.channels, self.mean.len())));
        }
        let c = signal.channels;
        let data = signal.data.iter().enumerate().map(|(i, &v)| (v - self.mean[i % c]) / self.std[i % c]).collect();
        Ok(Signal::new(data, c))
    }

    /// Every sample of `ds` standardised.
    pub fn apply_dataset(&self, ds: &Dataset) -> Result<Dataset> {
        let mut out = ds.clone();
        for s in &mut out.samples {
            s.signal = self.apply(&s.signal)?;
        }
        Ok(out)
    }
}

/// Standardisation of a real-valued target (fitted on the training split): the regressors learn
/// `(y - mean) / sd` and their outputs are mapped back to the target's units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TargetScale {
    /// The training targets' mean.
    pub mean: f64,
    /// The training targets' SD (1 for a constant target).
    pub sd: f64,
}

impl TargetScale {
    /// Fits the scale on `ds`'s real targets (an error when it has none).
    pub fn fit(ds: &Dataset) -> Result<TargetScale> {
        let v = ds.real_targets()?;
        if v.is_empty() {
            return Err(DataError::invalid(format!("{}: no samples to fit the target scale on", ds.name)));
        }
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64;
        Ok(TargetScale { mean, sd: if var.sqrt() < 1e-12 { 1.0 } else { var.sqrt() } })
    }
    /// `y` in standard units.
    pub fn standardise(&self, y: f64) -> f64 {
        (y - self.mean) / self.sd
    }
    /// A standard-unit value `z` back in the target's units.
    pub fn restore(&self, z: f64) -> f64 {
        z * self.sd + self.mean
    }
}

/// A signal cropped or zero-padded to exactly `len` steps, with `mask[t] = true` on padding.
#[derive(Debug, Clone, PartialEq)]
pub struct Fixed {
    /// `len × channels` values, row-major.
    pub data: Vec<f32>,
    /// `true` on the padded time steps.
    pub pad_mask: Vec<bool>,
}

/// Crops (keeping the first `len` steps) or pads with zeros at the end. Zero is the mean of a
/// standardised channel, so padding adds no spurious signal.
pub fn fix_length(signal: &Signal, len: usize) -> Fixed {
    let c = signal.channels;
    let keep = signal.len().min(len);
    let mut data = Vec::with_capacity(len * c);
    data.extend_from_slice(&signal.data[..keep * c]);
    data.resize(len * c, 0.0);
    let mut pad_mask = vec![false; keep];
    pad_mask.resize(len, true);
    Fixed { data, pad_mask }
}

/// Keeps the named channels, in order, and the modalities that lie wholly inside them.
pub fn select_channels(ds: &Dataset, names: &[String]) -> Result<Dataset> {
    let idx: Vec<usize> = names
        .iter()
        .map(|n| {
            ds.channel_names
                .iter()
                .position(|c| c == n)
                .ok_or_else(|| DataError::invalid(format!("channel `{n}` not in the data (has: {})", ds.channel_names.join(", "))))
        })
        .collect::<Result<_>>()?;
    let mut out = ds.clone();
    for s in &mut out.samples {
        s.signal = s.signal.select(&idx);
    }
    out.channel_names = names.to_vec();
    out.modalities = ds
        .modalities
        .iter()
        .filter_map(|m| {
            let ch: Option<Vec<usize>> = m.channels.iter().map(|c| idx.iter().position(|i| i == c)).collect();
            ch.map(|channels| crate::dataset::Modality { name: m.name.clone(), channels })
        })
        .collect();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::{Sample, Target, TaskKind};

    fn ds(signals: Vec<Signal>) -> Dataset {
        Dataset {
            name: "t".into(),
            samples: signals
                .into_iter()
                .map(|signal| Sample { signal, target: Target::Class(0), group: None, partition: None, streams: Vec::new() })
                .collect(),
            channel_names: vec!["a".into(), "b".into()],
            modalities: vec![],
            class_names: vec!["x".into()],
            task: TaskKind::Classification,
            streams: Vec::new(),
            rate_hz: None,
        }
    }

    #[test]
    fn standardizer_gives_zero_mean_unit_variance() {
        let d = ds(vec![Signal::new(vec![1.0, 5.0, 3.0, 5.0], 2), Signal::new(vec![5.0, 5.0], 2)]);
        let s = Standardizer::fit(&d);
        assert!((s.mean[0] - 3.0).abs() < 1e-6);
        assert!((s.std[0] - (8.0f32 / 3.0).sqrt()).abs() < 1e-6);
        assert_eq!(s.std[1], 1.0, "constant channel is left unscaled");
        let z = s.apply_dataset(&d).unwrap();
        let col0: Vec<f32> = z.samples.iter().flat_map(|s| (0..s.signal.len()).map(|t| s.signal.at(t, 0)).collect::<Vec<_>>()).collect();
        let m: f32 = col0.iter().sum::<f32>() / 3.0;
        let v: f32 = col0.iter().map(|x| (x - m) * (x - m)).sum::<f32>() / 3.0;
        assert!(m.abs() < 1e-6 && (v - 1.0).abs() < 1e-5);
        assert!(s.apply(&Signal::new(vec![1.0; 3], 3)).is_err());
    }

    #[test]
    fn fix_length_crops_and_pads_with_mask() {
        let s = Signal::new(vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0], 2);
        let f = fix_length(&s, 2);
        assert_eq!(f.data, vec![1.0, 2.0, 3.0, 4.0]);
        assert_eq!(f.pad_mask, vec![false, false]);
        let f = fix_length(&s, 4);
        assert_eq!(f.data, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 0.0, 0.0]);
        assert_eq!(f.pad_mask, vec![false, false, false, true]);
    }

    #[test]
    fn select_channels_reorders_and_rejects_unknown() {
        let d = ds(vec![Signal::new(vec![1.0, 2.0], 2)]);
        let s = select_channels(&d, &["b".into(), "a".into()]).unwrap();
        assert_eq!(s.samples[0].signal.data, vec![2.0, 1.0]);
        let e = select_channels(&d, &["zz".into()]).unwrap_err().to_string();
        assert!(e.contains("`zz`"), "{e}");
    }
}
