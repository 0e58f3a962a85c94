//! k-nearest-neighbour classification under multivariate *dependent* DTW (DTW_D: one warping
//! path for all channels, squared-Euclidean local cost, as aeon), full window or a Sakoe-Chiba
//! band. Exact: LB_Kim and LB_Keogh lower bounds prune candidates (visited in order of their
//! bound, so the search stops at the first bound above the k-th best distance) and the DTW
//! recurrence abandons a candidate as soon as a whole row exceeds that distance.
//!
//! Written here because the crates measured on this machine are either univariate only
//! (augurs-dtw) or have no pruning and abandon (dtw_rs 0.10: 67 ms per 1-NN query against 500 series of 160 × 6, measured on this machine
//! kind); `dtw_rs` is the cross-check in the tests.

use crate::state::{expect_finite, expect_in, split_by, State};
use rayon::prelude::*;
use touchstone_data::learn::{Fit, FitRegressor, Predict, PredictValue};
use touchstone_data::{DataError, Dataset, Result, Signal};

/// Hyper-parameters: `k` neighbours, `band` as a fraction of the series length (None = full
/// window).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct KnnDtw {
    /// Neighbours that vote (classification) or are averaged (regression).
    pub k: usize,
    /// Sakoe–Chiba band as a fraction of the series length; `None`: unconstrained.
    pub band: Option<f64>,
}

impl KnnDtw {
    /// The thesis's setting: 3 neighbours, majority vote, full window.
    pub fn thesis() -> Self {
        KnnDtw { k: 3, band: None }
    }
}

/// A series in f64, row-major `[len × channels]`, with its LB_Keogh envelope for a band.
#[derive(Debug, Clone)]
struct Series {
    data: Vec<f64>,
    len: usize,
}

impl Series {
    fn from_signal(s: &Signal) -> Series {
        Series { data: s.data.iter().map(|&v| v as f64).collect(), len: s.len() }
    }
    #[inline]
    fn row(&self, t: usize, c: usize) -> &[f64] {
        &self.data[t * c..(t + 1) * c]
    }
}

#[inline]
fn sqdist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

#[inline(always)]
fn sqnorm(a: &[f64]) -> f64 {
    a.iter().fold(0.0, |s, &x| s + x * x)
}

/// The DTW local cost ‖a − b‖² as ‖a‖² + ‖b‖² − 2 a·b: with the norms computed once per step this
/// takes one multiply-add per channel instead of three operations (the batched path's hot loop).
/// Every path (scalar and batched) uses this same expression, so they agree bit for bit.
#[inline(always)]
fn local_cost(an: f64, bn: f64, a: &[f64], b: &[f64]) -> f64 {
    let dot = a.iter().zip(b).fold(0.0, |s, (&x, &y)| s + x * y);
    (an + bn) - 2.0 * dot
}

/// The columns row `i` may visit: `|j - i·(m-1)/(n-1)| ≤ w` (the diagonal for unequal lengths).
#[inline]
fn window(i: usize, n: usize, m: usize, w: Option<usize>) -> (usize, usize) {
    match w {
        None => (0, m - 1),
        Some(w) => {
            let centre = if n > 1 { (i as f64 * (m - 1) as f64 / (n - 1) as f64).round() as usize } else { 0 };
            (centre.saturating_sub(w), (centre + w).min(m - 1))
        }
    }
}

/// Reusable rows of the DTW recurrence.
#[derive(Default)]
pub struct Scratch {
    prev: Vec<f64>,
    cur: Vec<f64>,
}

/// DTW_D distance of `a` and `b` (row-major, `channels` wide) if it is at most `bound`, else
/// `f64::INFINITY` (computed only until every cell of a row exceeds `bound`: early abandoning).
pub fn distance(a: &[f64], b: &[f64], channels: usize, band: Option<usize>, bound: f64, scratch: &mut Scratch) -> f64 {
    let (n, m) = (a.len() / channels, b.len() / channels);
    if n == 0 || m == 0 {
        return f64::INFINITY;
    }
    // A band must at least bridge the length difference, or no path exists.
    let band = band.map(|w| w.max(n.abs_diff(m)));
    let Scratch { prev, cur } = scratch;
    prev.clear();
    prev.resize(m + 1, f64::INFINITY);
    cur.clear();
    cur.resize(m + 1, f64::INFINITY);
    // Index j+1 holds column j; index 0 is the virtual column before the first.
    prev[0] = 0.0;
    let (mut lo_prev, mut hi_prev) = (0usize, 0usize); // prev row's finite span (indices)
    for i in 0..n {
        let (lo, hi) = window(i, n, m, band);
        let ai = &a[i * channels..(i + 1) * channels];
        let an = sqnorm(ai);
        // Cells this row reads from `cur` on its left and the next row reads above: clear them.
        cur[lo] = f64::INFINITY;
        let mut left = f64::INFINITY;
        let mut row_min = f64::INFINITY;
        for j in lo..=hi {
            let bj = &b[j * channels..(j + 1) * channels];
            let cost = local_cost(an, sqnorm(bj), ai, bj);
            let v = cost + fmin(fmin(prev[j], prev[j + 1]), left);
            cur[j + 1] = v;
            left = v;
            row_min = fmin(row_min, v);
        }
        if row_min > bound {
            return f64::INFINITY;
        }
        // Stale values of two rows ago beyond this row's span must read as infinite.
        for k in (hi + 2)..=(hi_prev + 1).min(m) {
            cur[k] = f64::INFINITY;
        }
        for k in lo_prev..lo {
            cur[k] = f64::INFINITY;
        }
        if i == 0 {
            prev[0] = f64::INFINITY;
        }
        std::mem::swap(prev, cur);
        lo_prev = lo;
        hi_prev = hi + 1;
    }
    if prev[m] > bound {
        f64::INFINITY
    } else {
        prev[m]
    }
}

/// Candidates compared at once by [`distance_lanes`]: two AVX-512 registers of eight f64 lanes
/// (four AVX2 registers), so at least two independent dependency chains run through the
/// recurrence's serial add-min while the next cells' costs are computed out of order.
pub const LANES: usize = 16;

/// `min` without NaN handling (inputs are finite): one `vminpd` instead of min + compare + blend.
#[inline(always)]
fn fmin(a: f64, b: f64) -> f64 {
    if a < b {
        a
    } else {
        b
    }
}

/// Reusable rows of [`distance_lanes`]: the previous and the current row of the recurrence.
pub type LaneRows = [Vec<[f64; LANES]>; 2];

/// DTW_D of `q` against `LANES` candidates of equal length `m`, interleaved `[m][channels][LANES]`,
/// with the same arithmetic per lane as [`distance`] (so the same distances, bit for bit). A lane
/// above `bound` comes back infinite; the whole batch is abandoned once every lane's row exceeds it.
#[inline(always)]
fn distance_lanes_body(
    q: &[f64],
    cands: &[f64],
    norms: &[f64],
    channels: usize,
    band: Option<usize>,
    bound: f64,
    rows: &mut LaneRows,
) -> [f64; LANES] {
    let n = q.len() / channels;
    let m = cands.len() / (channels * LANES);
    let inf = [f64::INFINITY; LANES];
    let [prev, cur] = rows;
    prev.clear();
    prev.resize(m + 1, inf);
    cur.clear();
    cur.resize(m + 1, inf);
    prev[0] = [0.0; LANES];
    let mut hi_prev = 0usize;
    let stride = channels * LANES;
    for i in 0..n {
        let (lo, hi) = window(i, n, m, band);
        let qi = &q[i * channels..(i + 1) * channels];
        let qn = sqnorm(qi);
        cur[lo] = inf;
        let mut left = inf;
        let mut row_min = inf;
        // One fused pass: a cell's local cost and the better of the two cells above do not depend
        // on the cell to the left, so the CPU computes them ahead while the serial add-min of
        // the previous cells is still in flight.
        let above = prev[lo..hi + 2].windows(2);
        let cells = cands[lo * stride..(hi + 1) * stride].chunks_exact(stride);
        let bns = norms[lo * LANES..(hi + 1) * LANES].chunks_exact(LANES);
        for (((out, up), b), bn) in cur[lo + 1..hi + 2].iter_mut().zip(above).zip(cells).zip(bns) {
            let mut dot = [0.0f64; LANES];
            for (bc, &qc) in b.chunks_exact(LANES).zip(qi) {
                for l in 0..LANES {
                    dot[l] += qc * bc[l];
                }
            }
            let mut v = [0.0f64; LANES];
            for l in 0..LANES {
                let cost = (qn + bn[l]) - 2.0 * dot[l];
                v[l] = cost + fmin(fmin(up[0][l], up[1][l]), left[l]);
                row_min[l] = fmin(row_min[l], v[l]);
            }
            *out = v;
            left = v;
        }
        if row_min.iter().all(|&r| r > bound) {
            return inf;
        }
        for k in (hi + 2)..=(hi_prev + 1).min(m) {
            cur[k] = inf;
        }
        std::mem::swap(prev, cur);
        hi_prev = hi + 1;
    }
    let mut out = prev[m];
    for v in &mut out {
        if *v > bound {
            *v = f64::INFINITY;
        }
    }
    out
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
/// # Safety
/// The CPU must have AVX-512F, AVX2 and FMA (checked by `distance_lanes` before the call).
unsafe fn distance_lanes_avx512(
    q: &[f64],
    cands: &[f64],
    norms: &[f64],
    channels: usize,
    band: Option<usize>,
    bound: f64,
    rows: &mut LaneRows,
) -> [f64; LANES] {
    distance_lanes_body(q, cands, norms, channels, band, bound, rows)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
/// # Safety
/// The CPU must have AVX2 and FMA (checked by `distance_lanes` before the call).
unsafe fn distance_lanes_avx2(
    q: &[f64],
    cands: &[f64],
    norms: &[f64],
    channels: usize,
    band: Option<usize>,
    bound: f64,
    rows: &mut LaneRows,
) -> [f64; LANES] {
    distance_lanes_body(q, cands, norms, channels, band, bound, rows)
}

/// `distance_lanes_body`, compiled for AVX-512 or AVX2 when the CPU has it (runtime dispatch:
/// the binary stays portable to any x86-64).
/// `cands` is `[m][channels][LANES]`, `norms` the per-step squared norms `[m][LANES]`.
pub fn distance_lanes(
    q: &[f64],
    cands: &[f64],
    norms: &[f64],
    channels: usize,
    band: Option<usize>,
    bound: f64,
    rows: &mut LaneRows,
) -> [f64; LANES] {
    let band = band.map(|w| w.max((q.len() / channels).abs_diff(cands.len() / (channels * LANES))));
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports the enabled features (checked just above).
            return unsafe { distance_lanes_avx512(q, cands, norms, channels, band, bound, rows) };
        }
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            // SAFETY: as above.
            return unsafe { distance_lanes_avx2(q, cands, norms, channels, band, bound, rows) };
        }
    }
    distance_lanes_body(q, cands, norms, channels, band, bound, rows)
}

/// Lower bound from the two cells every warping path contains.
#[inline]
fn lb_kim(q: &Series, c: &Series, ch: usize) -> f64 {
    let first = sqdist(q.row(0, ch), c.row(0, ch));
    if q.len > 1 && c.len > 1 {
        first + sqdist(q.row(q.len - 1, ch), c.row(c.len - 1, ch))
    } else {
        first
    }
}

/// Per-channel upper/lower envelopes of `q` over ±w steps.
fn envelope(q: &Series, ch: usize, w: usize) -> (Vec<f64>, Vec<f64>) {
    let n = q.len;
    let mut upper = vec![f64::MIN; n * ch];
    let mut lower = vec![f64::MAX; n * ch];
    for t in 0..n {
        let (a, b) = (t.saturating_sub(w), (t + w).min(n - 1));
        for s in a..=b {
            for c in 0..ch {
                let v = q.data[s * ch + c];
                upper[t * ch + c] = upper[t * ch + c].max(v);
                lower[t * ch + c] = lower[t * ch + c].min(v);
            }
        }
    }
    (upper, lower)
}

/// LB_Keogh for DTW_D: each candidate point is matched to some query point within the band,
/// so it costs at least its squared distance to the query's envelope there.
#[inline]
fn lb_keogh(upper: &[f64], lower: &[f64], c: &Series) -> f64 {
    // Branch-free (at most one of the two gaps is positive), so it vectorises.
    c.data.iter().zip(upper.iter().zip(lower)).fold(0.0, |s, (&x, (&u, &l))| {
        let above = if x > u { x - u } else { 0.0 };
        let below = if l > x { l - x } else { 0.0 };
        s + above * above + below * below
    })
}

/// `LANES` training series of one length, interleaved for [`distance_lanes`] at fit time.
struct Block {
    /// Training indices; a short last block repeats its final member (its result is ignored).
    members: Vec<usize>,
    data: Vec<f64>,
    norms: Vec<f64>,
}

impl Block {
    fn new(members: Vec<usize>, train: &[Series], ch: usize) -> Block {
        let len = train[members[0]].len;
        let pick = |l: usize| &train[members[l.min(members.len() - 1)]];
        let mut data = Vec::with_capacity(len * ch * LANES);
        let mut norms = Vec::with_capacity(len * LANES);
        for t in 0..len {
            for c in 0..ch {
                for l in 0..LANES {
                    data.push(pick(l).data[t * ch + c]);
                }
            }
            for l in 0..LANES {
                norms.push(sqnorm(pick(l).row(t, ch)));
            }
        }
        Block { members, data, norms }
    }
}

/// A fitted KNN-DTW: the standardised training series and their targets.
pub struct KnnDtwModel {
    params: KnnDtw,
    train: Vec<Series>,
    labels: Vec<usize>,
    n_classes: usize,
    /// Regression: the training targets (the prediction is the mean over the k neighbours).
    values: Vec<f64>,
    channels: usize,
    /// Present when every training series has the same length (the batched search).
    blocks: Option<(usize, Vec<Block>)>,
}

impl KnnDtw {
    /// Checks the hyper-parameters and indexes the training series (targets filled in by the caller).
    fn index(&self, train: &Dataset) -> Result<KnnDtwModel> {
        if self.k == 0 {
            return Err(DataError::invalid("knn-dtw: k must be at least 1"));
        }
        if let Some(b) = self.band {
            if !(0.0..=1.0).contains(&b) {
                return Err(DataError::invalid(format!("knn-dtw: band {b} is not a fraction in [0, 1]")));
            }
        }
        let series: Vec<Series> = train.samples.iter().map(|s| Series::from_signal(&s.signal)).collect();
        Ok(KnnDtwModel::indexed(*self, series, train.n_channels()))
    }
}

impl KnnDtwModel {
    /// The model over `series` (targets filled in by the caller), with the batched search's
    /// blocks when every series has the same length.
    fn indexed(params: KnnDtw, series: Vec<Series>, ch: usize) -> KnnDtwModel {
        let blocks = (!series.is_empty() && series.iter().all(|s| s.len == series[0].len)).then(|| {
            let idx: Vec<usize> = (0..series.len()).collect();
            (series[0].len, idx.chunks(LANES).map(|m| Block::new(m.to_vec(), &series, ch)).collect())
        });
        KnnDtwModel { params, train: series, labels: Vec::new(), n_classes: 0, values: Vec::new(), channels: ch, blocks }
    }

    /// Training series kept.
    pub fn n_series(&self) -> usize {
        self.train.len()
    }

    /// Channels of the series.
    pub fn n_channels(&self) -> usize {
        self.channels
    }

    /// Whether it was fitted on a real target (else on classes).
    pub fn is_regression(&self) -> bool {
        !self.values.is_empty()
    }

    /// Classes it was fitted on (0 for a regressor).
    pub fn n_classes(&self) -> usize {
        self.n_classes
    }

    /// Writes the training series and their targets into `st` under `knn.*`: the series as the
    /// f32 values they were read as (their f64 copies are exact), with each one's length.
    pub fn save(&self, st: &mut State) {
        st.put_usize("knn.k", [self.params.k]);
        st.put_f64("knn.band", self.params.band.into_iter().collect());
        st.put_usize("knn.n_channels", [self.channels]);
        st.put_usize("knn.lengths", self.train.iter().map(|s| s.len));
        st.put_f32("knn.series", self.train.iter().flat_map(|s| s.data.iter().map(|&v| v as f32)).collect());
        if self.is_regression() {
            st.put_f64("knn.values", self.values.clone());
        } else {
            st.put_usize("knn.labels", self.labels.iter().copied());
            st.put_usize("knn.n_classes", [self.n_classes]);
        }
    }

    /// Reads a model [`save`](Self::save) wrote, checking every count and range.
    pub fn load(st: &State) -> Result<KnnDtwModel> {
        let k = st.scalar("knn.k")?;
        expect_in("knn.k", &[k], 1..=1 << 20)?;
        let band = st.f64("knn.band")?;
        let band = match band {
            [] => None,
            [b] if (0.0..=1.0).contains(b) => Some(*b),
            _ => return Err(DataError::invalid(format!("tensor `knn.band`: {band:?}, expected no value or one fraction in [0, 1]"))),
        };
        let ch = st.scalar("knn.n_channels")?;
        expect_in("knn.n_channels", &[ch], 1..=1 << 16)?;
        let lengths = st.usizes("knn.lengths")?;
        expect_in("knn.lengths", &lengths, 1..=1 << 24)?;
        let sizes: Vec<usize> = lengths.iter().map(|l| l * ch).collect();
        let flat = st.f32_len("knn.series", sizes.iter().sum(), "the lengths × channels of knn.lengths")?;
        expect_finite("knn.series", flat)?;
        let series =
            split_by(flat, &sizes).into_iter().zip(&lengths).map(|(d, &len)| Series { data: d.into_iter().map(f64::from).collect(), len }).collect();
        let n = lengths.len();
        let mut model = KnnDtwModel::indexed(KnnDtw { k, band }, series, ch);
        if st.names().any(|s| s == "knn.values") {
            model.values = st.f64_len("knn.values", n, "one per series of knn.lengths")?.to_vec();
            expect_finite("knn.values", &model.values)?;
        } else {
            model.n_classes = st.scalar("knn.n_classes")?;
            expect_in("knn.n_classes", &[model.n_classes], 2..=1 << 20)?;
            model.labels = st.usizes_len("knn.labels", n, "one per series of knn.lengths")?;
            expect_in("knn.labels", &model.labels, 0..=model.n_classes - 1)?;
        }
        if n == 0 {
            return Err(DataError::invalid("tensor `knn.lengths`: no series, expected the training series"));
        }
        Ok(model)
    }

    /// Each signal's class and a one-hot row of it (the neighbours' vote decides one class).
    pub fn predict_proba(&self, signals: &[Signal]) -> Result<Vec<(usize, Vec<f32>)>> {
        let k = self.n_classes;
        Ok(Predict::predict(self, signals)?.into_iter().map(|c| (c, (0..k).map(|i| (i == c) as u8 as f32).collect())).collect())
    }
}

impl Fit for KnnDtw {
    type Model = KnnDtwModel;
    fn fit(&self, train: &Dataset) -> Result<KnnDtwModel> {
        train.require_classification()?;
        Ok(KnnDtwModel { labels: train.labels()?, n_classes: train.n_classes(), ..self.index(train)? })
    }
}

impl FitRegressor for KnnDtw {
    type Model = KnnDtwModel;
    fn fit_regressor(&self, train: &Dataset) -> Result<KnnDtwModel> {
        Ok(KnnDtwModel { values: train.real_targets()?, ..self.index(train)? })
    }
}

impl KnnDtwModel {
    fn band_steps(&self, len: usize) -> Option<usize> {
        self.params.band.map(|b| (b * len as f64).ceil() as usize)
    }

    /// The `k` nearest training series of `q` as (distance, index), nearest first; ties in
    /// distance go to the lower training index (as a stable argmin would).
    pub fn neighbours(&self, q: &Signal) -> Vec<(f64, usize)> {
        let ch = self.channels;
        let q = Series::from_signal(q);
        let w = self.band_steps(q.len);
        let env = envelope(&q, ch, w.unwrap_or(q.len));
        let lbs: Vec<f64> = self
            .train
            .iter()
            .map(|c| {
                let kim = lb_kim(&q, c, ch);
                let keogh = if c.len == q.len { lb_keogh(&env.0, &env.1, c) } else { 0.0 };
                kim.max(keogh)
            })
            .collect();
        let k = self.params.k.min(self.train.len());
        let mut best: Vec<(f64, usize)> = Vec::with_capacity(k + 1);
        let push = |best: &mut Vec<(f64, usize)>, d: f64, i: usize| {
            if d.is_finite() && (best.len() < k || (d, i) < best[k - 1]) {
                let pos = best.partition_point(|&(bd, bi)| (bd, bi) < (d, i));
                best.insert(pos, (d, i));
                best.truncate(k);
            }
        };
        // The bounds are exact but the distance is computed through the norm expansion, which can
        // round a hair below the textbook value: prune only with a margin, so ties stay exact.
        let prunes = |lb: f64, bound: f64| lb > bound + 1e-9 * bound.abs() + 1e-12;
        let bound_of = |best: &Vec<(f64, usize)>| if best.len() == k { best[k - 1].0 } else { f64::INFINITY };
        match &self.blocks {
            Some((len, blocks)) if *len == q.len => {
                // Visit blocks in order of their best member's bound; stop at the first that cannot win.
                let mut order: Vec<(f64, usize)> =
                    blocks.iter().enumerate().map(|(b, blk)| (blk.members.iter().map(|&i| lbs[i]).fold(f64::INFINITY, f64::min), b)).collect();
                order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                let mut rows: LaneRows = Default::default();
                for &(lb, b) in &order {
                    let bound = bound_of(&best);
                    if prunes(lb, bound) {
                        break;
                    }
                    let blk = &blocks[b];
                    let d = distance_lanes(&q.data, &blk.data, &blk.norms, ch, w, bound, &mut rows);
                    for (l, &i) in blk.members.iter().enumerate() {
                        push(&mut best, d[l], i);
                    }
                }
            }
            _ => {
                let mut order: Vec<(f64, usize)> = lbs.iter().copied().zip(0..).collect();
                order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                let mut scratch = Scratch::default();
                for &(lb, i) in &order {
                    let bound = bound_of(&best);
                    if prunes(lb, bound) {
                        break;
                    }
                    push(&mut best, distance(&q.data, &self.train[i].data, ch, w, bound, &mut scratch), i);
                }
            }
        }
        best
    }

    fn vote(&self, nn: &[(f64, usize)]) -> usize {
        let mut votes = vec![0usize; self.n_classes];
        for &(_, i) in nn {
            votes[self.labels[i]] += 1;
        }
        let top = *votes.iter().max().unwrap_or(&0);
        // A tie goes to the tied class with the nearest member.
        nn.iter().map(|&(_, i)| self.labels[i]).find(|&c| votes[c] == top).unwrap_or(0)
    }
}

impl KnnDtwModel {
    fn check(&self, signals: &[Signal]) -> Result<()> {
        match signals.iter().enumerate().find(|(_, s)| s.channels != self.channels) {
            Some((i, s)) => {
                Err(DataError::invalid(format!("knn-dtw: sample {i} has {} channels, the model was fitted on {}", s.channels, self.channels)))
            }
            None => Ok(()),
        }
    }
}

impl PredictValue for KnnDtwModel {
    fn predict_values(&self, signals: &[Signal]) -> Result<Vec<f64>> {
        if self.values.is_empty() {
            return Err(DataError::invalid("knn-dtw: this model was fitted on classes, not on a real target"));
        }
        self.check(signals)?;
        Ok(signals
            .par_iter()
            .map(|s| {
                let nn = self.neighbours(s);
                nn.iter().map(|&(_, i)| self.values[i]).sum::<f64>() / nn.len().max(1) as f64
            })
            .collect())
    }
    fn n_params(&self) -> usize {
        self.train.iter().map(|s| s.data.len()).sum()
    }
}

impl Predict for KnnDtwModel {
    fn predict(&self, signals: &[Signal]) -> Result<Vec<usize>> {
        if self.labels.is_empty() {
            return Err(DataError::invalid("knn-dtw: this model was fitted on a real target, not on classes"));
        }
        self.check(signals)?;
        Ok(signals.par_iter().map(|s| self.vote(&self.neighbours(s))).collect())
    }
    fn n_params(&self) -> usize {
        self.train.iter().map(|s| s.data.len()).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The textbook O(nm) recurrence over the full matrix (with the same window rule).
    fn reference(a: &[f64], b: &[f64], ch: usize, w: Option<usize>) -> f64 {
        let (n, m) = (a.len() / ch, b.len() / ch);
        let w = w.map(|w| w.max(n.abs_diff(m)));
        let mut d = vec![vec![f64::INFINITY; m + 1]; n + 1];
        d[0][0] = 0.0;
        for i in 1..=n {
            let (lo, hi) = window(i - 1, n, m, w);
            for j in (lo + 1)..=(hi + 1) {
                let cost = sqdist(&a[(i - 1) * ch..i * ch], &b[(j - 1) * ch..j * ch]);
                d[i][j] = cost + d[i - 1][j - 1].min(d[i - 1][j]).min(d[i][j - 1]);
            }
        }
        d[n][m]
    }

    fn series(seed: u64, n: usize, ch: usize) -> Vec<f64> {
        use rand::{Rng, SeedableRng};
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n * ch).map(|_| r.random_range(-1.0..1.0)).collect()
    }

    #[test]
    fn matches_the_full_matrix_recurrence_for_bands_and_unequal_lengths() {
        let mut s = Scratch::default();
        for (n, m, ch) in [(20, 20, 3), (17, 23, 2), (1, 5, 1), (30, 12, 4)] {
            let (a, b) = (series(n as u64, n, ch), series(100 + m as u64, m, ch));
            for w in [None, Some(0), Some(2), Some(5)] {
                let want = reference(&a, &b, ch, w);
                let got = distance(&a, &b, ch, w, f64::INFINITY, &mut s);
                assert!((got - want).abs() < 1e-9 * want.max(1.0), "n {n} m {m} w {w:?}: {got} vs {want}");
                // Abandoning: a bound below the distance gives infinity, a bound at or above gives the distance.
                assert_eq!(distance(&a, &b, ch, w, want * 0.5, &mut s), f64::INFINITY);
                assert_eq!(distance(&a, &b, ch, w, got, &mut s), got);
            }
        }
    }

    #[test]
    fn lane_batches_give_the_scalar_distances_bit_for_bit() {
        let (n, ch) = (33, 3);
        let q = series(7, n, ch);
        let cands: Vec<Vec<f64>> = (0..LANES).map(|l| series(50 + l as u64, n, ch)).collect();
        let mut inter = Vec::new();
        let mut norms = Vec::new();
        for t in 0..n {
            for c in 0..ch {
                for cand in &cands {
                    inter.push(cand[t * ch + c]);
                }
            }
            for cand in &cands {
                norms.push(sqnorm(&cand[t * ch..(t + 1) * ch]));
            }
        }
        let mut rows: LaneRows = Default::default();
        for w in [None, Some(3)] {
            let scalar: Vec<f64> = cands.iter().map(|c| distance(&q, c, ch, w, f64::INFINITY, &mut Scratch::default())).collect();
            let lanes = distance_lanes(&q, &inter, &norms, ch, w, f64::INFINITY, &mut rows);
            assert_eq!(lanes.to_vec(), scalar, "band {w:?}");
            // With a bound between the distances, the lanes above it are infinite, the others exact.
            let mut sorted = scalar.clone();
            sorted.sort_by(f64::total_cmp);
            let bound = (sorted[1] + sorted[2]) / 2.0;
            let cut = distance_lanes(&q, &inter, &norms, ch, w, bound, &mut rows);
            for l in 0..LANES {
                assert_eq!(cut[l], if scalar[l] <= bound { scalar[l] } else { f64::INFINITY });
            }
        }
    }

    #[test]
    fn agrees_with_dtw_rs_on_multivariate_frames() {
        let (a, b) = (series(1, 40, 3), series(2, 40, 3));
        let fa: Vec<[f64; 3]> = a.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
        let fb: Vec<[f64; 3]> = b.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
        use dtw_rs::Solution;
        let r = dtw_rs::dtw_with_distance(&fa, &fb, |x: &[f64; 3], y: &[f64; 3]| sqdist(x, y));
        let got = distance(&a, &b, 3, None, f64::INFINITY, &mut Scratch::default());
        assert!((got - r.distance()).abs() < 1e-9, "{got} vs dtw_rs {}", r.distance());
    }

    #[test]
    fn lower_bounds_never_exceed_the_distance() {
        for seed in 0..50u64 {
            let (q, c) = (Series { data: series(seed, 25, 2), len: 25 }, Series { data: series(seed + 500, 25, 2), len: 25 });
            for w in [1usize, 3, 25] {
                let d = distance(&q.data, &c.data, 2, Some(w), f64::INFINITY, &mut Scratch::default());
                let (u, l) = envelope(&q, 2, w);
                assert!(lb_keogh(&u, &l, &c) <= d + 1e-12, "LB_Keogh above DTW");
                assert!(lb_kim(&q, &c, 2) <= d + 1e-12, "LB_Kim above DTW");
            }
        }
    }
}
