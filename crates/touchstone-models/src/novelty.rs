//! A classifier's novelty score (issue 35): how unlike the exemplar memory — the training
//! windows the folder keeps for `adapt` — a window's spectral signature
//! ([`touchstone_data::signature`]) is, as its local outlier factor among the memory's.
//!
//! Why the memory and not the logits: the energy of the logits only sees what the network learnt
//! to tell apart, and a terrain it never saw that looks to it like a known one gets a confident,
//! low-energy answer. On the wheeled-robot set, leave one terrain out, over five seeds
//! (docs/results/novelty-scores), the energy told the unseen terrain from held-out known windows
//! with AUROC 0.541 ± 0.092 (below 0.5 on some seeds: more confident on the new terrain), the
//! plain distance to the third nearest memory window 0.710 ± 0.016, and the earlier score, their
//! standardised sum, 0.703 ± 0.078 (docs/results/adapt-seeds). Two choices raised the memory's
//! score to 0.886 ± 0.016:
//!
//! * each signature entry weighted by how well it separates the memory's classes (the square
//!   root of its Fisher ratio, between-class over within-class variance): entries that vary as
//!   much within a terrain as between terrains (speed, noise bins) stop drowning the ones that
//!   tell ground apart (the distance 0.710 → 0.792);
//! * the local outlier factor (Breunig et al., SIGMOD 2000) instead of the distance itself: a
//!   window's reachability distance to its nearest memory windows relative to theirs to their own
//!   neighbours, so a terrain whose windows spread widely (rough ground) does not make its whole
//!   neighbourhood look familiar (0.792 → 0.873; 0.886 with the signature's three resolutions).
//!
//! Adding the energy to it lowered the average (0.835 ± 0.072: it is inverted on some seeds), so
//! the score is the factor alone; the energy stays what a runtime without the memory (an ONNX
//! graph) compares with its own threshold.

use crate::adapt::Exemplars;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use touchstone_data::signature::SignaturePlan;
use touchstone_data::transform::Standardizer;
use touchstone_data::{Sample, Signal};

/// Neighbours of the local outlier factor.
pub const NEIGHBOURS: usize = 10;

/// The memory windows of one class the score is computed against (the first in the memory's
/// order, which are those a memory of this size would hold: `train` picks round-robin over the
/// recordings). The replay uses the whole memory ([`crate::adapt::DEFAULT_PER_CLASS`], 256); the
/// factor does better on fewer: leaving ploughed ground out of the terrain set (the CLI's
/// novelty test), AUROC 0.908 against 128 windows a class and 0.837 against 256; in the
/// adaptation study's memory sweep (seed 0) 0.886 against 128, 0.885 against 256 and 0.846
/// against 512. It also halves the scan.
pub const SCORED_PER_CLASS: usize = 128;

/// Validation windows below which a threshold on the memory's score is not calibrated (a
/// quantile of a handful of scores): the calibration then uses the energy alone.
pub const MIN_CALIBRATION_WINDOWS: usize = 20;

/// The smallest within-class variance a Fisher ratio divides by (entries are standardised over
/// the memory, so their variance is 1): an entry constant within every class weighs at most
/// √(1 / 0.01) = 10 times an uninformative one instead of without bound.
const MIN_WITHIN_VARIANCE: f32 = 0.01;

/// Keeps a reachability density finite where memory windows coincide (as scikit-learn's LOF).
const DENSITY_EPSILON: f32 = 1e-10;

/// Spans, in windows at the training stride, whose false-alarm rate on the validation runs the
/// calibration measures ([`StreamNovelty`]); a stream may smooth over any span.
pub const STREAM_SPANS: [usize; 3] = [5, 10, 20];

/// The span a stream smooths over unless asked otherwise: 10 windows, 0.9 s more of the same
/// ground on the wheeled-robot set (0.1 s apart), where the smoothed score told unseen terrain
/// apart with AUROC 0.911 ± 0.017 over five seeds against 0.886 per window
/// (docs/results/novelty-scores; 5 windows 0.900, 20 windows 0.927).
pub const DEFAULT_STREAM_SPAN: usize = 10;

/// The longest span a stream may smooth over (a minute of windows 0.1 s apart).
pub const MAX_STREAM_SPAN: usize = 600;

/// A stream's novelty score (issue 35): the geometric mean of the memory's factor over the
/// windows of the last `span` training strides, judged against the per-window threshold. The
/// factor's logarithm is averaged: the factor is a ratio, and one isolated window (a factor of
/// 10) should not outweigh nine ordinary ones.
///
/// Why the per-window threshold and not one calibrated on the smoothed validation scores: the
/// smoothed scores spread less, so their own 95th percentile sits lower (1.083 against 1.129 in
/// the CLI's novelty test), and another day's run of a known terrain, whose scores sit a little
/// higher as a whole, then crossed it in 56 % of its windows against 36 % window by window. On
/// the per-window threshold the smoothed score raised 35 % there and caught 95 % of the unseen
/// terrain's windows against 92 %: the same rule, a steadier score. The calibration measures the
/// rate it gives on the validation runs (consecutive windows one training stride apart).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StreamNovelty {
    /// Steps between consecutive windows of a validation run (the training data's stride): a
    /// span of n windows covers n × stride steps of a stream.
    pub stride_steps: usize,
    /// The smoothed score's false-alarm rate on the validation runs, for each span of
    /// [`STREAM_SPANS`] they were long enough for, shortest first.
    pub spans: Vec<SpanRate>,
}

/// What one smoothing span does on the validation runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpanRate {
    /// Windows (training strides) averaged.
    pub windows: usize,
    /// The share of smoothed validation scores above the per-window threshold.
    pub false_alarm_rate: f64,
    /// Smoothed validation scores it was measured on (one per window with `windows − 1` run
    /// windows before it).
    pub calibration_scores: usize,
}

impl StreamNovelty {
    /// The calibration of the smoothed score on validation windows in their split's order, each
    /// with its memory factor, against the per-window `threshold`: runs are found as
    /// consecutive windows that overlap one stride apart (the stride most consecutive pairs
    /// share); each span of [`STREAM_SPANS`] with at least [`MIN_CALIBRATION_WINDOWS`] smoothed
    /// scores is measured. `None` where windows do not come in runs that long (separate cases).
    pub fn calibrate(signals: &[&Signal], factors: &[f32], threshold: f32) -> Option<StreamNovelty> {
        if signals.len() != factors.len() || factors.iter().any(|f| !(f.is_finite() && *f > 0.0)) {
            return None;
        }
        let shifts: Vec<Option<usize>> = signals.windows(2).map(|w| stride_between(w[0], w[1])).collect();
        let mut counts: BTreeMap<usize, usize> = BTreeMap::new();
        shifts.iter().flatten().for_each(|&s| *counts.entry(s).or_default() += 1);
        // The most common shift, the smaller on a tie.
        let stride = counts.iter().max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(a.0)))?.0.to_owned();
        // Runs: maximal chains of windows one stride apart.
        let logs: Vec<f64> = factors.iter().map(|&f| (f as f64).ln()).collect();
        let mut runs: Vec<&[f64]> = Vec::new();
        let mut start = 0;
        for (i, s) in shifts.iter().enumerate() {
            if *s != Some(stride) {
                runs.push(&logs[start..=i]);
                start = i + 1;
            }
        }
        runs.push(&logs[start..]);
        let spans = STREAM_SPANS
            .iter()
            .filter_map(|&n| {
                let smoothed: Vec<f32> = runs.iter().flat_map(|r| r.windows(n).map(|w| (w.iter().sum::<f64>() / n as f64).exp() as f32)).collect();
                let above = smoothed.iter().filter(|&&v| v > threshold).count();
                (smoothed.len() >= MIN_CALIBRATION_WINDOWS).then(|| SpanRate {
                    windows: n,
                    false_alarm_rate: above as f64 / smoothed.len() as f64,
                    calibration_scores: smoothed.len(),
                })
            })
            .collect::<Vec<_>>();
        // A pair of windows that happen to overlap is no run: a span needs enough of them.
        (!spans.is_empty()).then_some(StreamNovelty { stride_steps: stride, spans })
    }

    /// `field: what was expected` for a calibration that cannot smooth.
    pub(crate) fn check(&self) -> std::result::Result<(), String> {
        if self.stride_steps == 0 || self.spans.is_empty() || self.spans.iter().any(|s| s.windows < 2 || !(0.0..=1.0).contains(&s.false_alarm_rate)) {
            return Err(format!(
                "novelty.stream: stride_steps {}, spans {:?}: expected a stride ≥ 1 and at least one span of ≥ 2 windows, rates in [0, 1]",
                self.stride_steps,
                self.spans.iter().map(|s| (s.windows, s.false_alarm_rate)).collect::<Vec<_>>()
            ));
        }
        Ok(())
    }
}

/// The shift s (1 ≤ s < T) with `b` = `a` moved s steps on: `b`'s first T − s steps are `a`'s
/// last, bit for bit (consecutive windows of one run), else `None`. The smallest such shift.
pub(crate) fn stride_between(a: &Signal, b: &Signal) -> Option<usize> {
    let c = a.channels;
    if c == 0 || b.channels != c || a.data.len() != b.data.len() {
        return None;
    }
    let t = a.data.len() / c;
    let same = |x: &[f32], y: &[f32]| x.iter().zip(y).all(|(u, v)| u.to_bits() == v.to_bits());
    (1..t).find(|&s| same(&a.data[s * c..(s + 1) * c], &b.data[..c]) && same(&a.data[s * c..], &b.data[..(t - s) * c]))
}

/// The stream's side of [`StreamNovelty`]: the factors of the windows of the last span.
#[derive(Debug, Clone)]
pub struct NoveltySmoother {
    /// Steps of stream per training stride.
    stride: u64,
    /// The span asked for, in training strides.
    span: usize,
    /// (step, log factor) of the windows classified within the span, oldest first.
    history: std::collections::VecDeque<(u64, f64)>,
    /// The step of the first window since the start or the last reset.
    first: Option<u64>,
}

impl NoveltySmoother {
    /// Smooths over `span` (2 to [`MAX_STREAM_SPAN`]) training strides of `stride_steps` steps.
    pub fn new(stride_steps: usize, span: usize) -> std::result::Result<NoveltySmoother, String> {
        if !(2..=MAX_STREAM_SPAN).contains(&span) || stride_steps == 0 {
            return Err(format!("a novelty window of {span}: expected 1 (each window alone) to {MAX_STREAM_SPAN} windows"));
        }
        Ok(NoveltySmoother { stride: stride_steps as u64, span, history: Default::default(), first: None })
    }

    /// The span asked for.
    pub fn span(&self) -> usize {
        self.span
    }

    /// Forgets the windows held (a gap in the stream).
    pub fn reset(&mut self) {
        self.history.clear();
        self.first = None;
    }

    /// Adds the factor of the window ending at stream step `step` (steps increasing); returns
    /// the geometric mean of the factors over the last `span` strides, or over the strides held
    /// since the start or the last reset where fewer, and that count of strides.
    pub fn observe(&mut self, step: u64, factor: f32) -> (f32, usize) {
        let first = *self.first.get_or_insert(step);
        self.history.push_back((step, (factor.max(f32::MIN_POSITIVE) as f64).ln()));
        while self.history.front().is_some_and(|&(s, _)| s + self.stride * self.span as u64 <= step) {
            self.history.pop_front();
        }
        let held = ((step - first) / self.stride + 1) as usize;
        let mean = self.history.iter().map(|&(_, l)| l).sum::<f64>() / self.history.len() as f64;
        (mean.exp() as f32, held.min(self.span))
    }
}

/// How the memory enters a model's novelty score ([`crate::artifact::Novelty::memory`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MemoryNovelty {
    /// Neighbours of the local outlier factor (score `memory-lof`); the neighbour the plain
    /// distance was taken to (`energy+memory`, written before the factor).
    pub neighbours: usize,
    /// The threshold on the energy alone at the same false-alarm rate: what a folder without its
    /// memory, or a runtime that has only the logits (an exported ONNX graph), compares with.
    pub energy_threshold: f32,
    /// `energy+memory` folders only (written before the factor): the standardisation of their
    /// sum, read so that such folders load, not used (they are judged on the energy alone).
    #[serde(default, skip_serializing)]
    pub energy_mean: Option<f32>,
    /// As [`energy_mean`](Self::energy_mean).
    #[serde(default, skip_serializing)]
    pub energy_std: Option<f32>,
    /// As [`energy_mean`](Self::energy_mean).
    #[serde(default, skip_serializing)]
    pub distance_mean: Option<f32>,
    /// As [`energy_mean`](Self::energy_mean).
    #[serde(default, skip_serializing)]
    pub distance_std: Option<f32>,
}

impl MemoryNovelty {
    /// The calibration of a memory score with `neighbours` and the energy-only threshold.
    pub fn new(neighbours: usize, energy_threshold: f32) -> MemoryNovelty {
        MemoryNovelty { neighbours, energy_threshold, energy_mean: None, energy_std: None, distance_mean: None, distance_std: None }
    }

    /// `field: what was expected` for a calibration that cannot score.
    pub(crate) fn check(&self) -> std::result::Result<(), String> {
        if !self.energy_threshold.is_finite() || self.neighbours == 0 {
            return Err(format!(
                "novelty.memory: neighbours {}, energy_threshold {}: expected neighbours ≥ 1 and a finite threshold",
                self.neighbours, self.energy_threshold
            ));
        }
        Ok(())
    }
}

/// The memory's signatures, standardised and class-weighted, for the local outlier factor of
/// new windows.
#[derive(Debug, Clone)]
pub struct MemoryIndex {
    plan: SignaturePlan,
    standardizer: Standardizer,
    /// Each entry's class-separation weight (applied after standardising).
    weights: Vec<f32>,
    factor: LocalOutlierFactor,
}

impl MemoryIndex {
    /// The index of a memory (`None` for one of fewer than two windows): of each class, its
    /// first [`SCORED_PER_CLASS`] windows in the memory's order.
    pub fn new(memory: &Exemplars, neighbours: usize) -> Option<MemoryIndex> {
        Self::of_windows(memory, &scored_windows(memory), neighbours)
    }

    /// The index of the memory's windows `at` (indices into it).
    fn of_windows(memory: &Exemplars, at: &[usize], neighbours: usize) -> Option<MemoryIndex> {
        let plan = SignaturePlan::new();
        let signatures = at.iter().map(|&i| plan.signature(&memory.signals[i])).collect();
        Self::of_signatures(plan, signatures, at.iter().map(|&i| memory.labels[i]).collect(), neighbours)
    }

    /// The index of windows' signatures (by `plan`) and their classes.
    fn of_signatures(plan: SignaturePlan, signatures: Vec<Vec<f32>>, labels: Vec<usize>, neighbours: usize) -> Option<MemoryIndex> {
        let dim = signatures.first()?.len();
        if signatures.iter().any(|s| s.len() != dim) {
            return None;
        }
        // Each entry standardised over the memory: every signature as one time step of `dim`
        // channels (an entry constant over the memory keeps a spread of 1).
        let as_steps: Vec<Signal> = signatures.into_iter().map(|s| Signal::new(s, dim)).collect();
        let standardizer = Standardizer::fit_signals(as_steps.iter(), dim);
        let standardised: Vec<Vec<f32>> = as_steps.iter().map(|s| standardizer.apply(s).ok().map(|z| z.data)).collect::<Option<_>>()?;
        let weights = fisher_weights(&standardised, &labels, dim);
        let rows: Vec<f32> = standardised.iter().flat_map(|z| z.iter().zip(&weights).map(|(v, w)| v * w)).collect();
        let factor = LocalOutlierFactor::fit(rows, dim, neighbours)?;
        Some(MemoryIndex { plan, standardizer, weights, factor })
    }

    /// Windows scored against (at most [`SCORED_PER_CLASS`] of each class).
    pub fn len(&self) -> usize {
        self.factor.len()
    }

    /// Whether the memory is empty (never: [`MemoryIndex::new`] refuses one).
    pub fn is_empty(&self) -> bool {
        self.factor.len() == 0
    }

    /// Neighbours of the factor.
    pub fn neighbours(&self) -> usize {
        self.factor.neighbours
    }

    /// The local outlier factor of a raw window among the memory's: about 1 for a window as
    /// densely surrounded by memory windows as they are by each other, higher the more isolated.
    /// `None` for a window of other channels than the memory's.
    pub fn score(&self, signal: &Signal) -> Option<f32> {
        let sig = self.plan.signature(signal);
        if sig.len() != self.factor.dim {
            return None;
        }
        let z = self.standardizer.apply(&Signal::new(sig, self.factor.dim)).ok()?.data;
        let q: Vec<f32> = z.iter().zip(&self.weights).map(|(v, w)| v * w).collect();
        Some(self.factor.score(&q))
    }
}

/// The memory windows the score reads: of each class, its first [`SCORED_PER_CLASS`] in the
/// memory's order.
fn scored_windows(memory: &Exemplars) -> Vec<usize> {
    let mut seen: BTreeMap<usize, usize> = BTreeMap::new();
    (0..memory.labels.len())
        .filter(|&i| {
            let n = seen.entry(memory.labels[i]).or_default();
            *n += 1;
            *n <= SCORED_PER_CLASS
        })
        .collect()
}

/// Scores validation windows as if their recordings were new: each sample whose recording
/// ([`Sample::recording`]) also gave windows to the memory gets, in `factors`, its factor against
/// the memory without them. Partitions of one run share its day, ground and speed, so against
/// their own run's windows they score lower than a run never seen does, and a threshold set on
/// them calls far more than its rate of another day's known ground `unknown`. Leaving ploughed
/// ground out of the terrain set (the CLI's novelty test), other runs of the known terrains were
/// called `unknown` 34 % of the time with the threshold set on partitions against their own
/// runs, 23 % with it set so, while the unseen terrain's share fell from 0.92 to 0.87; over the
/// terrain study's leave-one-terrain-out splits (five seeds, numpy), held-out runs 16 % against
/// 7 %, the unseen terrain 56 % against 39 % (the AUROC, threshold-free, is unchanged). A sample keeps its factor where its class would keep
/// fewer than the factor's neighbours of other recordings (a class recorded in one run: without
/// it the class would be missing, not new). Returns how many samples were scored so.
pub fn score_as_new_recordings(memory: &Exemplars, neighbours: usize, samples: &[&Sample], factors: &mut [Option<f32>]) -> usize {
    let scored = scored_windows(memory);
    // Each memory window's signature once, whichever recordings leave it out.
    let plan = SignaturePlan::new();
    let signatures: BTreeMap<usize, Vec<f32>> = scored.iter().map(|&m| (m, plan.signature(&memory.signals[m]))).collect();
    let mut by_recording: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
    for (i, s) in samples.iter().enumerate() {
        if let Some(r) = s.recording().filter(|r| scored.iter().any(|&m| memory.recording(m) == Some(r))) {
            by_recording.entry(r).or_default().push(i);
        }
    }
    let mut rescored = 0;
    for (recording, at) in by_recording {
        let others: Vec<usize> = scored.iter().copied().filter(|&m| memory.recording(m) != Some(recording)).collect();
        let keeps_class = |class: usize| others.iter().filter(|&&m| memory.labels[m] == class).count() >= neighbours;
        let at: Vec<usize> = at.into_iter().filter(|&i| samples[i].target.class().is_some_and(keeps_class)).collect();
        if at.is_empty() {
            continue;
        }
        let without: Vec<Vec<f32>> = others.iter().map(|m| signatures[m].clone()).collect();
        let labels = others.iter().map(|&m| memory.labels[m]).collect();
        let Some(index) = MemoryIndex::of_signatures(plan.clone(), without, labels, neighbours) else { continue };
        for i in at {
            factors[i] = index.score(&samples[i].signal);
            rescored += 1;
        }
    }
    rescored
}

/// The local outlier factor (Breunig et al., SIGMOD 2000) of new points against a fitted set,
/// as scikit-learn's `LocalOutlierFactor(novelty=True)` computes it (`-score_samples`). A
/// brute-force scan: a memory holds hundreds of windows of a few hundred entries (384 × 330 for
/// the terrain set), below the size where a k-d tree or an approximate index pays for itself.
/// Written here because the crates that have it do not fit: `geo`'s is for 2-D points, and
/// `aprender` is a whole machine-learning framework brought in for a few lines over the scan.
#[derive(Debug, Clone)]
pub struct LocalOutlierFactor {
    rows: Vec<f32>,
    dim: usize,
    neighbours: usize,
    /// Each fitted point's distance to its k-th nearest other point.
    k_distance: Vec<f32>,
    /// Each fitted point's local reachability density.
    density: Vec<f32>,
}

impl LocalOutlierFactor {
    /// Fits `rows` (points of `dim` entries, concatenated) with `neighbours` neighbours (at most
    /// one fewer than the points). `None` for fewer than two points.
    pub fn fit(rows: Vec<f32>, dim: usize, neighbours: usize) -> Option<LocalOutlierFactor> {
        let n = rows.len().checked_div(dim).unwrap_or(0);
        if n < 2 || rows.len() != n * dim {
            return None;
        }
        let k = neighbours.clamp(1, n - 1);
        let mut lof = LocalOutlierFactor { rows, dim, neighbours: k, k_distance: Vec::new(), density: Vec::new() };
        // Each point's neighbours among the others, then the k-distances, then the densities
        // (which read the neighbours' k-distances).
        let near: Vec<Vec<(f32, usize)>> = (0..n).map(|i| lof.nearest(&lof.rows[i * dim..(i + 1) * dim], Some(i))).collect();
        lof.k_distance = near.iter().map(|nb| nb[k - 1].0).collect();
        lof.density = near.iter().map(|nb| lof.density_of(nb)).collect();
        Some(lof)
    }

    /// Points fitted.
    pub fn len(&self) -> usize {
        self.k_distance.len()
    }

    /// Whether no point is fitted (never: [`LocalOutlierFactor::fit`] refuses it).
    pub fn is_empty(&self) -> bool {
        self.k_distance.is_empty()
    }

    /// The factor of a new point `q` (`dim` entries): the mean density of its k nearest fitted
    /// points over its own.
    pub fn score(&self, q: &[f32]) -> f32 {
        let near = self.nearest(q, None);
        let neighbour_density = near.iter().map(|&(_, j)| self.density[j]).sum::<f32>() / near.len() as f32;
        neighbour_density / self.density_of(&near)
    }

    /// The k nearest fitted points to `q` (distance, index), nearest first, leaving out `skip`.
    /// Ties keep the lower index first.
    fn nearest(&self, q: &[f32], skip: Option<usize>) -> Vec<(f32, usize)> {
        let k = self.neighbours;
        let mut best: Vec<(f32, usize)> = Vec::with_capacity(k + 1);
        for (j, row) in self.rows.chunks_exact(self.dim).enumerate() {
            if Some(j) == skip {
                continue;
            }
            let d = squared_distance(row, q);
            if best.len() < k || d < best[k - 1].0 {
                let at = best.partition_point(|&(b, _)| b <= d);
                best.insert(at, (d, j));
                best.truncate(k);
            }
        }
        best.iter_mut().for_each(|b| b.0 = b.0.sqrt());
        best
    }

    /// The local reachability density of a point with neighbours `near`: the inverse of its
    /// mean reachability distance, `max(d(p, o), k-distance(o))`.
    fn density_of(&self, near: &[(f32, usize)]) -> f32 {
        let reach = near.iter().map(|&(d, j)| d.max(self.k_distance[j])).sum::<f32>() / near.len() as f32;
        1.0 / (reach + DENSITY_EPSILON)
    }
}

/// Each entry's weight: the square root of its Fisher ratio over the memory's classes (entries
/// standardised, so the total variance is 1 and between + within = 1), the within-class variance
/// floored at [`MIN_WITHIN_VARIANCE`]. A memory of one class has no ratio: every weight is 1.
fn fisher_weights(rows: &[Vec<f32>], labels: &[usize], dim: usize) -> Vec<f32> {
    let classes = labels.iter().copied().max().map_or(0, |m| m + 1);
    let mut sums = vec![vec![0f64; dim]; classes];
    let mut counts = vec![0usize; classes];
    for (r, &c) in rows.iter().zip(labels) {
        counts[c] += 1;
        sums[c].iter_mut().zip(r).for_each(|(s, &v)| *s += v as f64);
    }
    let present: Vec<usize> = (0..classes).filter(|&c| counts[c] > 0).collect();
    if present.len() < 2 {
        return vec![1.0; dim];
    }
    let n = rows.len() as f64;
    let total: Vec<f64> = (0..dim).map(|e| present.iter().map(|&c| sums[c][e]).sum::<f64>() / n).collect();
    let means: Vec<Vec<f64>> = (0..classes).map(|c| sums[c].iter().map(|s| s / counts[c].max(1) as f64).collect()).collect();
    let mut within = vec![0f64; dim];
    for (r, &c) in rows.iter().zip(labels) {
        within.iter_mut().zip(r).zip(&means[c]).for_each(|((w, &v), m)| *w += (v as f64 - m).powi(2));
    }
    (0..dim)
        .map(|e| {
            let between = present.iter().map(|&c| counts[c] as f64 * (means[c][e] - total[e]).powi(2)).sum::<f64>() / n;
            (between / (within[e] / n).max(MIN_WITHIN_VARIANCE as f64)).sqrt() as f32
        })
        .collect()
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
    fn a_window_like_the_memory_scores_lower_than_an_unlike_one() {
        // Memory: slow and fast tones at many phases.
        let signals: Vec<Signal> = (0..8).flat_map(|p| [tone(16.0, p), tone(4.0, p)]).collect();
        let labels = (0..16).map(|i| i % 2).collect();
        let index = MemoryIndex::new(&Exemplars { signals, labels, recordings: Vec::new() }, NEIGHBOURS).unwrap();
        assert_eq!((index.len(), index.neighbours()), (16, 10));
        let near = index.score(&tone(16.0, 11)).unwrap();
        let far = index.score(&tone(6.0, 0)).unwrap();
        assert!(near < far, "a seen tone at a new phase {near}, an unseen tone {far}");
        // Another channel count has no score; one window is no memory.
        assert_eq!(index.score(&Signal::new(vec![0.0; 128], 2)), None);
        assert!(MemoryIndex::new(&Exemplars { signals: vec![tone(4.0, 0)], labels: vec![0], recordings: Vec::new() }, 3).is_none());
    }

    #[test]
    fn a_validation_window_is_scored_without_its_own_recordings_windows_where_its_class_has_others() {
        use touchstone_data::Target;
        // Class 0 recorded in runs a (period 16) and b (period 18), class 1 in run c alone.
        let mut signals: Vec<Signal> = (0..12).map(|p| tone(16.0, p)).chain((0..12).map(|p| tone(18.0, p))).collect();
        signals.extend((0..12).map(|p| tone(4.0, p)));
        let labels: Vec<usize> = [0; 24].into_iter().chain([1; 12]).collect();
        let run = |r: &str, n: usize| std::iter::repeat_n(Some(r.to_string()), n);
        let recordings = run("a", 12).chain(run("b", 12)).chain(run("c", 12)).collect();
        let memory = Exemplars { signals, labels, recordings };
        let sample = |signal: Signal, class: usize, group: &str| Sample {
            signal,
            target: Target::Class(class),
            group: Some(group.into()),
            partition: None,
            streams: Vec::new(),
        };
        let samples = [sample(tone(16.0, 13), 0, "a/part3"), sample(tone(4.0, 13), 1, "c/part1"), sample(tone(16.0, 14), 0, "d/part0")];
        let index = MemoryIndex::new(&memory, NEIGHBOURS).unwrap();
        let before: Vec<Option<f32>> = samples.iter().map(|s| index.score(&s.signal)).collect();
        let mut factors = before.clone();
        assert_eq!(score_as_new_recordings(&memory, NEIGHBOURS, &samples.each_ref(), &mut factors), 1);
        // Run a's window: against the memory without run a, bit for bit.
        let keep: Vec<usize> = (12..36).collect();
        let without_a = Exemplars {
            signals: keep.iter().map(|&i| memory.signals[i].clone()).collect(),
            labels: keep.iter().map(|&i| memory.labels[i]).collect(),
            recordings: Vec::new(),
        };
        let reference = MemoryIndex::new(&without_a, NEIGHBOURS).unwrap().score(&samples[0].signal).unwrap();
        assert_eq!(factors[0].unwrap().to_bits(), reference.to_bits());
        assert!(factors[0].unwrap() > before[0].unwrap(), "its own run made it look familiar: {:?} against {:?}", factors[0], before[0]);
        // Run c is class 1's only one, and run d gave the memory nothing: both keep their factor.
        assert_eq!(factors[1..], before[1..]);
        // A memory read from a folder knows no recordings: nothing changes.
        let mut unchanged = before.clone();
        let read = Exemplars { recordings: Vec::new(), ..memory.clone() };
        assert_eq!(score_as_new_recordings(&read, NEIGHBOURS, &samples.each_ref(), &mut unchanged), 0);
        assert_eq!(unchanged, before);
    }

    #[test]
    fn the_score_reads_the_first_windows_of_each_class_only() {
        // Class 0: SCORED_PER_CLASS slow tones, then fast ones past the limit; class 1, later in
        // the memory (as adapt appends a new class): a few very slow tones.
        let mut signals: Vec<Signal> = (0..SCORED_PER_CLASS).map(|p| tone(16.0, p)).collect();
        let mut labels = vec![0; SCORED_PER_CLASS];
        signals.extend((0..20).map(|p| tone(4.0, p)));
        labels.extend([0; 20]);
        signals.extend((0..12).map(|p| tone(40.0, 3 * p)));
        labels.extend([1; 12]);
        let full = Exemplars { signals, labels, recordings: Vec::new() };
        let index = MemoryIndex::new(&full, NEIGHBOURS).unwrap();
        assert_eq!(index.len(), SCORED_PER_CLASS + 12);
        // The same as the index of the memory without the windows past the limit, bit for bit.
        let keep: Vec<usize> = (0..SCORED_PER_CLASS).chain(SCORED_PER_CLASS + 20..full.labels.len()).collect();
        let trimmed = Exemplars {
            signals: keep.iter().map(|&i| full.signals[i].clone()).collect(),
            labels: keep.iter().map(|&i| full.labels[i]).collect(),
            recordings: Vec::new(),
        };
        let reference = MemoryIndex::new(&trimmed, NEIGHBOURS).unwrap();
        for q in [tone(4.0, 7), tone(16.0, 5), tone(40.0, 1)] {
            assert_eq!(index.score(&q).unwrap().to_bits(), reference.score(&q).unwrap().to_bits());
        }
        // So a fast tone, kept in the memory for the replay only, is still far from what is scored.
        assert!(index.score(&tone(4.0, 7)).unwrap() > index.score(&tone(16.0, 5)).unwrap());
    }

    /// Windows of `t` steps of a 2-channel ramp run starting at `from`, `stride` apart.
    fn run(from: usize, windows: usize, t: usize, stride: usize) -> Vec<Signal> {
        (0..windows)
            .map(|w| {
                Signal::new(
                    (0..t)
                        .flat_map(|i| {
                            let k = (from + w * stride + i) as f32;
                            [k.sin(), 0.5 * k]
                        })
                        .collect(),
                    2,
                )
            })
            .collect()
    }

    #[test]
    fn runs_are_found_by_their_overlap_and_each_span_measures_its_false_alarms() {
        let t = 16;
        assert_eq!(stride_between(&run(0, 2, t, 3)[0], &run(0, 2, t, 3)[1]), Some(3));
        assert_eq!(stride_between(&run(0, 1, t, 3)[0], &run(500, 1, t, 3)[0]), None);
        // Two runs of 30 windows, 3 steps apart, then 5 separate cases.
        let mut signals = run(0, 30, t, 3);
        signals.extend(run(1000, 30, t, 3));
        signals.extend((0..5).map(|k| run(5000 + 100 * k, 1, t, 1).remove(0)));
        // Factors: ordinary ground at 1, one spike of 8 in the first run, above the threshold 1.5.
        let mut factors = vec![1.0f32; signals.len()];
        factors[10] = 8.0;
        let refs: Vec<&Signal> = signals.iter().collect();
        let c = StreamNovelty::calibrate(&refs, &factors, 1.5).unwrap();
        assert_eq!(c.stride_steps, 3);
        // Smoothed scores per span: each run's windows with span − 1 before them (no span crosses
        // from one run into the next, or into the separate cases). Span 5: the 5 means over the
        // spike are 8^(1/5) = 1.516 > 1.5; span 10: 8^(1/10) = 1.23, none above.
        let got: Vec<(usize, usize, f64)> = c.spans.iter().map(|s| (s.windows, s.calibration_scores, s.false_alarm_rate)).collect();
        assert_eq!(got, [(5, 52, 5.0 / 52.0), (10, 42, 0.0), (20, 22, 0.0)]);
        c.check().unwrap();
        // Runs too short for any span's 20 scores: none (here, 3 runs of 8 windows).
        let short: Vec<Signal> = (0..3).flat_map(|r| run(1000 * r, 8, t, 3)).collect();
        assert_eq!(StreamNovelty::calibrate(&short.iter().collect::<Vec<_>>(), &[1.0; 24], 1.5), None);
        // Separate cases only: no runs, no calibration; a factor that is not positive: none.
        let cases: Vec<Signal> = (0..40).map(|k| run(100 * k, 1, t, 1).remove(0)).collect();
        assert_eq!(StreamNovelty::calibrate(&cases.iter().collect::<Vec<_>>(), &[1.0; 40], 1.5), None);
        factors[0] = 0.0;
        assert_eq!(StreamNovelty::calibrate(&refs, &factors, 1.5), None);
    }

    #[test]
    fn a_stream_averages_the_log_factor_over_the_span_it_has_held() {
        assert!(NoveltySmoother::new(10, 1).unwrap_err().contains("expected 1 (each window alone) to 600"));
        let mut s = NoveltySmoother::new(10, 10).unwrap();
        // Classified every 5 steps (twice a training stride): what is held, strides counted.
        assert_eq!(s.observe(100, 2.0), (2.0, 1));
        for step in [105u64, 110, 115, 120, 125, 130, 135] {
            s.observe(step, 2.0);
        }
        let (score, windows) = s.observe(140, 2.0f32.powi(10));
        let expected = ((8.0 * 2f64.ln() + 10.0 * 2f64.ln()) / 9.0).exp() as f32;
        assert_eq!(windows, 5);
        assert!((score - expected).abs() < 1e-4 * expected, "{score} vs {expected}");
        // From step 190 on, ten strides: the windows of steps 90 < s ≤ 190 (19 of them: 8 of 2,
        // one of 1024, 10 of 1), then older ones drop out.
        let mut last = (0.0, 0);
        for step in (145..=190).step_by(5) {
            last = s.observe(step, 1.0);
        }
        let expected = ((8.0 * 2f64.ln() + 10.0 * 2f64.ln()) / 19.0).exp() as f32;
        assert_eq!(last.1, 10);
        assert!((last.0 - expected).abs() < 1e-4 * expected, "{} vs {expected}", last.0);
        for step in (195..=290).step_by(5) {
            last = s.observe(step, 1.0);
        }
        assert_eq!(last, (1.0, 10));
        // A gap forgets it all.
        s.reset();
        assert_eq!(s.observe(500, 3.0), (3.0, 1));
    }

    #[test]
    fn the_factor_equals_scikit_learns() {
        // sklearn.neighbors.LocalOutlierFactor(n_neighbors=3, novelty=True).fit(points), then
        // -score_samples(queries) (scikit-learn 1.x).
        let points = [[0.0, 0.0], [0.0, 1.0], [1.0, 0.0], [1.0, 1.0], [0.5, 0.5], [3.0, 3.0], [3.0, 4.0], [4.0, 3.0], [5.0, 5.0], [2.0, 0.0]];
        let lof = LocalOutlierFactor::fit(points.concat(), 2, 3).unwrap();
        let queries = [[0.5, 0.2], [2.0, 2.0], [10.0, 10.0], [3.2, 3.5]];
        let expected = [0.967_456_3, 1.574_528_4, 3.319_443_8, 0.949_967_1];
        for (q, e) in queries.iter().zip(expected) {
            let got = lof.score(q);
            assert!((got - e).abs() < 1e-5, "{q:?}: {got}, scikit-learn {e}");
        }
        // Fewer than two points, or rows that do not divide into points, fit nothing.
        assert!(LocalOutlierFactor::fit(vec![1.0, 2.0], 2, 3).is_none());
        assert!(LocalOutlierFactor::fit(vec![1.0, 2.0, 3.0], 2, 3).is_none());
    }

    #[test]
    fn an_entry_that_separates_the_classes_outweighs_one_that_does_not() {
        // Entry 0 is the class (±1, standardised), entry 1 alternates within each class.
        let rows: Vec<Vec<f32>> = (0..8).map(|i| vec![if i < 4 { -1.0 } else { 1.0 }, if i % 2 == 0 { -1.0 } else { 1.0 }]).collect();
        let labels: Vec<usize> = (0..8).map(|i| usize::from(i >= 4)).collect();
        let w = fisher_weights(&rows, &labels, 2);
        // Entry 0: between 1, within 0 floored at 0.01 → √100; entry 1: between 0.
        assert!((w[0] - 10.0).abs() < 1e-4 && w[1].abs() < 1e-6, "{w:?}");
        // One class: no ratio, every entry weighs the same.
        assert_eq!(fisher_weights(&rows, &[0; 8], 2), vec![1.0, 1.0]);
    }
}
