//! The second half of a classifier's novelty score (issue 35): how far a window's spectral
//! signature ([`touchstone_data::signature`]) lies from the exemplar memory's, the training
//! windows the folder keeps for `adapt`.
//!
//! Why two halves: the energy of the logits only sees what the network learnt to tell apart,
//! and a terrain it never saw that looks to it like a known one (ploughed ground to a model that
//! knows unploughed) gets a confident, low-energy answer. The distance to the nearest remembered
//! windows sees the input itself. On the wheeled-robot set, leave one terrain out, the energy
//! alone told the unseen terrain from held-out known windows with AUROC 0.67–0.76 on average,
//! the distance alone 0.70–0.75, and their sum (each standardised on the validation split) 0.82
//! (docs/results/novelty-loco): each catches terrains the other misses.

use crate::adapt::Exemplars;
use serde::{Deserialize, Serialize};
use touchstone_data::signature::SignaturePlan;
use touchstone_data::transform::Standardizer;
use touchstone_data::Signal;

/// Neighbours the distance is taken to (the k-th nearest signature): one stray memory window
/// near a new terrain does not make it familiar.
pub const NEIGHBOURS: usize = 3;

/// Validation windows below which the two halves cannot be standardised reliably (a mean and a
/// spread of a handful of scores): the calibration then uses the energy alone.
pub const MIN_CALIBRATION_WINDOWS: usize = 20;

/// How the memory distance enters a model's novelty score ([`crate::artifact::Novelty::memory`]):
/// the score is `(energy − energy_mean) / energy_std + (distance − distance_mean) / distance_std`,
/// both standardised on the validation windows it was calibrated on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MemoryNovelty {
    /// The distance is to the `neighbours`-th nearest memory window.
    pub neighbours: usize,
    /// Mean energy of the calibration windows.
    pub energy_mean: f32,
    /// Standard deviation of their energies.
    pub energy_std: f32,
    /// Mean memory distance of the calibration windows.
    pub distance_mean: f32,
    /// Standard deviation of their distances.
    pub distance_std: f32,
    /// The threshold on the energy alone at the same false-alarm rate: what a folder without its
    /// memory, or a runtime that has only the logits (an exported ONNX graph), compares with.
    pub energy_threshold: f32,
}

impl MemoryNovelty {
    /// The combined score of one window.
    pub fn combine(&self, energy: f32, distance: f32) -> f32 {
        (energy - self.energy_mean) / self.energy_std + (distance - self.distance_mean) / self.distance_std
    }

    /// `field: what was expected` for a calibration that cannot score.
    pub(crate) fn check(&self) -> std::result::Result<(), String> {
        let finite = [self.energy_mean, self.distance_mean, self.energy_threshold].iter().all(|v| v.is_finite());
        let spread = [self.energy_std, self.distance_std].iter().all(|v| v.is_finite() && *v > 0.0);
        if !finite || !spread || self.neighbours == 0 {
            return Err(format!(
                "novelty.memory: neighbours {}, means {} / {}, spreads {} / {}, energy_threshold {}: expected neighbours ≥ 1, finite means and threshold, positive spreads",
                self.neighbours, self.energy_mean, self.distance_mean, self.energy_std, self.distance_std, self.energy_threshold
            ));
        }
        Ok(())
    }
}

/// The memory's signatures, each entry standardised over the memory, for nearest-neighbour
/// distances. A brute-force scan: a memory holds hundreds of windows of a few hundred entries
/// (384 × 190 for the terrain set: ~8 µs per window on a Zen 5 core, beside ~8 µs for the
/// signature), below the size where a k-d tree or an approximate index pays for itself.
#[derive(Debug, Clone)]
pub struct MemoryIndex {
    plan: SignaturePlan,
    standardizer: Standardizer,
    rows: Vec<f32>,
    dim: usize,
    neighbours: usize,
}

impl MemoryIndex {
    /// The index of a memory (`None` for an empty one).
    pub fn new(memory: &Exemplars, neighbours: usize) -> Option<MemoryIndex> {
        let plan = SignaturePlan::new();
        let signatures: Vec<Vec<f32>> = memory.signals.iter().map(|s| plan.signature(s)).collect();
        let dim = signatures.first()?.len();
        // Each entry standardised over the memory: every signature as one time step of `dim`
        // channels (an entry constant over the memory keeps a spread of 1).
        let as_steps: Vec<Signal> = signatures.into_iter().map(|s| Signal::new(s, dim)).collect();
        let standardizer = Standardizer::fit_signals(as_steps.iter(), dim);
        let rows: Vec<f32> = as_steps.iter().map(|s| standardizer.apply(s).ok().map(|z| z.data)).collect::<Option<Vec<_>>>()?.concat();
        Some(MemoryIndex { plan, standardizer, neighbours: neighbours.clamp(1, as_steps.len()), rows, dim })
    }

    /// Windows in the memory.
    pub fn len(&self) -> usize {
        self.rows.len() / self.dim
    }

    /// Whether the memory is empty (never: [`MemoryIndex::new`] refuses one).
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// The neighbour the distance is taken to.
    pub fn neighbours(&self) -> usize {
        self.neighbours
    }

    /// Euclidean distance from a raw window's standardised signature to its
    /// [`neighbours`](Self::neighbours)-th nearest memory window. `None` for a window of other
    /// channels than the memory's.
    pub fn distance(&self, signal: &Signal) -> Option<f32> {
        let sig = self.plan.signature(signal);
        if sig.len() != self.dim {
            return None;
        }
        let q = self.standardizer.apply(&Signal::new(sig, self.dim)).ok()?.data;
        // The k smallest squared distances, kept sorted (k is small).
        let mut best = vec![f32::INFINITY; self.neighbours];
        for row in self.rows.chunks_exact(self.dim) {
            let d = squared_distance(row, &q);
            if d < best[self.neighbours - 1] {
                let at = best.partition_point(|&b| b <= d);
                best.insert(at, d);
                best.pop();
            }
        }
        Some(best[self.neighbours - 1].sqrt())
    }
}

/// ‖a − b‖² in LANES independent partial sums: a plain f32 sum is one dependency chain the
/// compiler may not reorder (3× the forward pass of a terrain model per window, measured); these
/// vectorise. Fixed order, so the same bits on every call.
fn squared_distance(a: &[f32], b: &[f32]) -> f32 {
    const LANES: usize = 16;
    let mut acc = [0f32; LANES];
    let (ca, cb) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
    let tail: f32 = ca.remainder().iter().zip(cb.remainder()).map(|(x, y)| (x - y) * (x - y)).sum();
    for (x, y) in ca.zip(cb) {
        for l in 0..LANES {
            let d = x[l] - y[l];
            acc[l] += d * d;
        }
    }
    acc.iter().sum::<f32>() + tail
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tone(period: f64, phase: usize) -> Signal {
        Signal::new((0..64).map(|i| (std::f64::consts::TAU * (i + phase) as f64 / period).sin() as f32).collect(), 1)
    }

    #[test]
    fn a_window_like_the_memory_is_nearer_than_an_unlike_one() {
        // Memory: slow and fast tones at many phases.
        let signals: Vec<Signal> = (0..8).flat_map(|p| [tone(16.0, p), tone(4.0, p)]).collect();
        let labels = (0..16).map(|i| i % 2).collect();
        let index = MemoryIndex::new(&Exemplars { signals, labels }, NEIGHBOURS).unwrap();
        assert_eq!((index.len(), index.neighbours()), (16, 3));
        let near = index.distance(&tone(16.0, 11)).unwrap();
        let far = index.distance(&tone(6.0, 0)).unwrap();
        assert!(near < far, "a seen tone at a new phase {near}, an unseen tone {far}");
        // Another channel count has no distance.
        assert_eq!(index.distance(&Signal::new(vec![0.0; 128], 2)), None);
        let calibration =
            MemoryNovelty { neighbours: 3, energy_mean: 1.0, energy_std: 2.0, distance_mean: 3.0, distance_std: 0.5, energy_threshold: 0.0 };
        assert_eq!(calibration.combine(5.0, 4.0), 2.0 + 2.0);
    }
}
