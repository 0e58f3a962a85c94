//! Unsupervised grouping: the point matrix every clustering method works on, the input scalings,
//! and the scores that judge a grouping against the true labels (clustering accuracy, NMI,
//! purity, adjusted Rand index) or without them (silhouette).
//!
//! A clustering method is a [`FitClusters`] value (its hyper-parameters) that groups the rows of
//! a [`Points`] matrix into `k` clusters and returns a [`Clustering`]: one label per row, the
//! cluster means in input space (the out-of-sample rule: nearest mean) and, for methods that
//! cluster in a learned space (DEC), that embedding.

use crate::dataset::{Dataset, Signal};
use crate::error::{DataError, Result};
use serde::{Deserialize, Serialize};

/// `n` rows of `d` features, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Points {
    /// Rows.
    pub n: usize,
    /// Features per row.
    pub d: usize,
    /// `n × d` values, row-major.
    pub data: Vec<f64>,
}

impl Points {
    /// `n` rows of `d` features from `data` (row-major); an error unless `data` holds `n · d` finite values.
    pub fn new(n: usize, d: usize, data: Vec<f64>) -> Result<Points> {
        if data.len() != n * d {
            return Err(DataError::invalid(format!("points: {} values for {n} rows × {d} features", data.len())));
        }
        if let Some(i) = data.iter().position(|v| !v.is_finite()) {
            return Err(DataError::invalid(format!("points: row {}, feature {}: value {} is not finite", i / d.max(1), i % d.max(1), data[i])));
        }
        Ok(Points { n, d, data })
    }

    /// Row `i`'s `d` features.
    pub fn row(&self, i: usize) -> &[f64] {
        &self.data[i * self.d..(i + 1) * self.d]
    }

    /// Every signal of `ds` flattened (time-major) into one row. All signals must have one length.
    pub fn from_dataset(ds: &Dataset) -> Result<Points> {
        let signals: Vec<&Signal> = ds.samples.iter().map(|s| &s.signal).collect();
        Points::from_signals(&ds.name, &signals)
    }

    /// One row per signal, its time steps × channels flattened (every signal must have the same shape); `name` goes into the error.
    pub fn from_signals(name: &str, signals: &[&Signal]) -> Result<Points> {
        let Some(first) = signals.first() else {
            return Err(DataError::invalid(format!("{name}: no samples to cluster")));
        };
        let d = first.data.len();
        let mut data = Vec::with_capacity(d * signals.len());
        for (i, s) in signals.iter().enumerate() {
            if s.data.len() != d {
                return Err(DataError::invalid(format!(
                    "{name}: sample {i} has {} values ({} steps × {} channels), sample 0 has {d}: clustering needs equal-length signals",
                    s.data.len(),
                    s.len(),
                    s.channels
                )));
            }
            data.extend(s.data.iter().map(|&v| v as f64));
        }
        Points::new(signals.len(), d, data)
    }

    /// Squared Euclidean distance from row `i` to `other`.
    pub fn sq_dist(&self, i: usize, other: &[f64]) -> f64 {
        self.row(i).iter().zip(other).map(|(a, b)| (a - b) * (a - b)).sum()
    }

    /// The mean of each cluster's rows (a cluster without rows keeps a zero mean).
    pub fn cluster_means(&self, labels: &[usize], k: usize) -> Points {
        let mut m = vec![0.0; k * self.d];
        let mut count = vec![0usize; k];
        for (i, &l) in labels.iter().enumerate() {
            count[l] += 1;
            for (a, b) in m[l * self.d..(l + 1) * self.d].iter_mut().zip(self.row(i)) {
                *a += b;
            }
        }
        for (c, &n) in count.iter().enumerate() {
            for v in &mut m[c * self.d..(c + 1) * self.d] {
                *v /= n.max(1) as f64;
            }
        }
        Points { n: k, d: self.d, data: m }
    }

    /// The index of the nearest row of `centres` for every row.
    pub fn nearest(&self, centres: &Points) -> Vec<usize> {
        (0..self.n)
            .map(|i| (0..centres.n).map(|c| (c, self.sq_dist(i, centres.row(c)))).min_by(|a, b| a.1.total_cmp(&b.1)).map_or(0, |(c, _)| c))
            .collect()
    }
}

/// How features are scaled before clustering (fitted on the rows being clustered).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scaling {
    /// As recorded.
    None,
    /// Each feature to mean 0, SD 1.
    Standard,
    /// Each feature to its empirical CDF in [0, 1] (rank-based: robust to the heavy tails of raw
    /// electrode values, where one outlier feature would rule Euclidean distances).
    Quantile,
    /// Each series (each channel of each sample) z-normalised on its own, as the UCR clustering
    /// literature does.
    Series,
}

impl std::str::FromStr for Scaling {
    type Err = DataError;
    fn from_str(s: &str) -> Result<Scaling> {
        Ok(match s {
            "none" => Scaling::None,
            "standard" => Scaling::Standard,
            "quantile" => Scaling::Quantile,
            "series" => Scaling::Series,
            _ => return Err(DataError::invalid(format!("scaling `{s}`: expected none, standard, quantile or series"))),
        })
    }
}

/// A fitted scaling, to apply to the fit rows and to later rows alike.
#[derive(Debug, Clone)]
pub struct Scaler {
    kind: Scaling,
    /// Standard: (mean, sd) per feature. Quantile: sorted values per feature.
    columns: Vec<Vec<f64>>,
    channels: usize,
}

impl Scaler {
    /// `channels` is the signals' channel count (for `Series`).
    pub fn fit(kind: Scaling, x: &Points, channels: usize) -> Scaler {
        let column = |j: usize| (0..x.n).map(move |i| x.data[i * x.d + j]);
        let columns = match kind {
            Scaling::Standard => (0..x.d)
                .map(|j| {
                    let mean = column(j).sum::<f64>() / x.n as f64;
                    let var = column(j).map(|v| (v - mean) * (v - mean)).sum::<f64>() / x.n as f64;
                    vec![mean, if var > 1e-24 { var.sqrt() } else { 1.0 }]
                })
                .collect(),
            Scaling::Quantile => (0..x.d)
                .map(|j| {
                    let mut v: Vec<f64> = column(j).collect();
                    v.sort_by(f64::total_cmp);
                    v
                })
                .collect(),
            Scaling::None | Scaling::Series => Vec::new(),
        };
        Scaler { kind, columns, channels: channels.max(1) }
    }

    /// `x` scaled with the statistics this scaler was fitted on.
    pub fn apply(&self, x: &Points) -> Points {
        let mut out = x.clone();
        match self.kind {
            Scaling::None => {}
            Scaling::Standard => {
                for row in out.data.chunks_mut(x.d) {
                    for (v, c) in row.iter_mut().zip(&self.columns) {
                        *v = (*v - c[0]) / c[1];
                    }
                }
            }
            Scaling::Quantile => {
                for row in out.data.chunks_mut(x.d) {
                    for (v, sorted) in row.iter_mut().zip(&self.columns) {
                        *v = empirical_cdf(sorted, *v);
                    }
                }
            }
            Scaling::Series => {
                let c = self.channels;
                let steps = x.d / c;
                for row in out.data.chunks_mut(x.d) {
                    for ch in 0..c {
                        let vals = (0..steps).map(|t| row[t * c + ch]);
                        let mean = vals.clone().sum::<f64>() / steps as f64;
                        let sd = (vals.map(|v| (v - mean) * (v - mean)).sum::<f64>() / steps as f64).sqrt();
                        let sd = if sd > 1e-12 { sd } else { 1.0 };
                        for t in 0..steps {
                            row[t * c + ch] = (row[t * c + ch] - mean) / sd;
                        }
                    }
                }
            }
        }
        out
    }
}

/// The mid-rank CDF of `v` among `sorted` (ties share their average rank), in [0, 1].
fn empirical_cdf(sorted: &[f64], v: f64) -> f64 {
    let below = sorted.partition_point(|&s| s < v);
    let upto = sorted.partition_point(|&s| s <= v);
    if sorted.len() < 2 {
        return 0.5;
    }
    let rank = (below + upto) as f64 / 2.0;
    (rank / sorted.len() as f64).clamp(0.0, 1.0)
}

/// A grouping of `n` rows into clusters `0..k`.
#[derive(Debug, Clone)]
pub struct Clustering {
    /// The cluster of each row, in `0..k`.
    pub labels: Vec<usize>,
    /// Cluster means (one row per cluster, so `centroids.n` is the cluster count) in the space the method was given (the rule for new rows: nearest mean).
    pub centroids: Points,
    /// The space the method grouped in, where it is not the input (DEC's latent vectors).
    pub embedding: Option<Points>,
}

impl Clustering {
    /// Labels in `0..k` for the rows of `x`, with their input-space means as centroids.
    pub fn from_labels(x: &Points, labels: Vec<usize>, k: usize) -> Clustering {
        let centroids = x.cluster_means(&labels, k);
        Clustering { labels, centroids, embedding: None }
    }

    /// Clusters for new rows: the nearest cluster mean.
    pub fn assign(&self, x: &Points) -> Result<Vec<usize>> {
        if x.d != self.centroids.d {
            return Err(DataError::invalid(format!("points have {} features, the clustering was fitted on {}", x.d, self.centroids.d)));
        }
        Ok(x.nearest(&self.centroids))
    }
}

/// A clustering method: hyper-parameters that group rows into `k` clusters (seeded).
pub trait FitClusters {
    /// Groups the rows of `x` into `k` clusters, deterministically for a given `seed`.
    fn fit_clusters(&self, x: &Points, k: usize, seed: u64) -> Result<Clustering>;
}

/// External scores of a grouping against the true classes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ClusterScores {
    /// Best one-to-one matching of clusters to classes (Hungarian algorithm), fraction matched.
    pub accuracy: f64,
    /// Normalised mutual information, arithmetic-mean normalisation (as scikit-learn).
    pub nmi: f64,
    /// Fraction of rows in their cluster's majority class.
    pub purity: f64,
    /// Adjusted Rand index.
    pub ari: f64,
}

/// Counts `[cluster][class]`.
fn contingency(truth: &[usize], pred: &[usize]) -> Vec<Vec<u64>> {
    let nc = truth.iter().max().map_or(0, |m| m + 1);
    let nk = pred.iter().max().map_or(0, |m| m + 1);
    let mut t = vec![vec![0u64; nc]; nk];
    for (&c, &k) in truth.iter().zip(pred) {
        t[k][c] += 1;
    }
    t
}

fn entropy(counts: impl Iterator<Item = u64>, n: f64) -> f64 {
    counts.filter(|&c| c > 0).map(|c| c as f64 / n).map(|p| -p * p.ln()).sum()
}

/// NMI, ARI and cluster purity of `pred` against the true classes `truth` (same length, not empty).
pub fn cluster_scores(truth: &[usize], pred: &[usize]) -> Result<ClusterScores> {
    if truth.len() != pred.len() || truth.is_empty() {
        return Err(DataError::invalid(format!("cluster scores: {} true labels for {} assignments", truth.len(), pred.len())));
    }
    let n = truth.len() as f64;
    let t = contingency(truth, pred);
    let (nk, nc) = (t.len(), t[0].len());
    // Hungarian matching on a square matrix (pathfinding's kuhn_munkres needs rows ≤ columns).
    let m = nk.max(nc);
    let weights = pathfinding::matrix::Matrix::from_fn(m, m, |(i, j)| if i < nk && j < nc { t[i][j] as i64 } else { 0 });
    let (matched, _) = pathfinding::kuhn_munkres::kuhn_munkres(&weights);
    let rows: Vec<u64> = t.iter().map(|r| r.iter().sum()).collect();
    let cols: Vec<u64> = (0..nc).map(|j| t.iter().map(|r| r[j]).sum()).collect();
    let (hk, hc) = (entropy(rows.iter().copied(), n), entropy(cols.iter().copied(), n));
    let mut mi = 0.0;
    for (i, r) in t.iter().enumerate() {
        for (j, &c) in r.iter().enumerate() {
            if c > 0 {
                let c = c as f64;
                mi += c / n * (c * n / (rows[i] as f64 * cols[j] as f64)).ln();
            }
        }
    }
    let nmi = if hk + hc <= 1e-15 { 1.0 } else { (2.0 * mi / (hk + hc)).clamp(0.0, 1.0) };
    let purity = t.iter().map(|r| *r.iter().max().unwrap_or(&0)).sum::<u64>() as f64 / n;
    let comb2 = |x: u64| (x as f64) * (x as f64 - 1.0) / 2.0;
    let index: f64 = t.iter().flatten().map(|&c| comb2(c)).sum();
    let (a, b) = (rows.iter().map(|&x| comb2(x)).sum::<f64>(), cols.iter().map(|&x| comb2(x)).sum::<f64>());
    let expected = a * b / comb2(truth.len() as u64).max(1.0);
    let max_index = (a + b) / 2.0;
    let ari = if (max_index - expected).abs() < 1e-12 { 1.0 } else { (index - expected) / (max_index - expected) };
    Ok(ClusterScores { accuracy: matched as f64 / n, nmi, purity, ari })
}

/// Silhouette of every row (Euclidean): (b − a) / max(a, b), a the mean distance to its own
/// cluster, b the smallest mean distance to another cluster; 0 for a row alone in its cluster.
/// Needs 2 ≤ clusters ≤ n − 1.
pub fn silhouette_samples(x: &Points, labels: &[usize]) -> Result<Vec<f64>> {
    if labels.len() != x.n {
        return Err(DataError::invalid(format!("silhouette: {} labels for {} rows", labels.len(), x.n)));
    }
    let k = labels.iter().max().map_or(0, |m| m + 1);
    let mut size = vec![0usize; k];
    for &l in labels {
        size[l] += 1;
    }
    let used = size.iter().filter(|&&s| s > 0).count();
    if used < 2 || used >= x.n {
        return Err(DataError::invalid(format!("silhouette needs between 2 and n − 1 clusters; got {used} for {} rows", x.n)));
    }
    let mut out = Vec::with_capacity(x.n);
    let mut sums = vec![0.0f64; k];
    for i in 0..x.n {
        sums.iter_mut().for_each(|s| *s = 0.0);
        let ri = x.row(i);
        for j in 0..x.n {
            if j != i {
                sums[labels[j]] += x.sq_dist(j, ri).sqrt();
            }
        }
        let own = labels[i];
        if size[own] <= 1 {
            out.push(0.0);
            continue;
        }
        let a = sums[own] / (size[own] - 1) as f64;
        let b = (0..k).filter(|&c| c != own && size[c] > 0).map(|c| sums[c] / size[c] as f64).fold(f64::INFINITY, f64::min);
        let m = a.max(b);
        out.push(if m > 0.0 { (b - a) / m } else { 0.0 });
    }
    Ok(out)
}

/// Mean silhouette coefficient of the grouping `labels` of `x` (−1 … 1, higher is better separated).
pub fn silhouette(x: &Points, labels: &[usize]) -> Result<f64> {
    let s = silhouette_samples(x, labels)?;
    Ok(s.iter().sum::<f64>() / s.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scores_of_a_hand_worked_grouping() {
        // Classes 0,0,0,1,1,1; clusters 0,0,1,1,1,1.
        let truth = [0, 0, 0, 1, 1, 1];
        let pred = [0, 0, 1, 1, 1, 1];
        let s = cluster_scores(&truth, &pred).unwrap();
        // Best matching: cluster 0 → class 0 (2), cluster 1 → class 1 (3): 5/6.
        assert!((s.accuracy - 5.0 / 6.0).abs() < 1e-12);
        assert!((s.purity - 5.0 / 6.0).abs() < 1e-12);
        // Contingency [[2,0],[1,3]]: pairs together 1+0+0+3 = 4; rows C(2,2)+C(4,2) = 7, columns 3+3 = 6;
        // expected 7·6/15 = 2.8; max (7+6)/2 = 6.5: ARI = 1.2 / 3.7.
        assert!((s.ari - 1.2 / 3.7).abs() < 1e-12, "{}", s.ari);
        // MI by hand: cells (2/6) ln(2·6/(2·3)) + (1/6) ln(1·6/(4·3)) + (3/6) ln(3·6/(4·3)).
        let mi = 2.0 / 6.0 * (2.0f64).ln() + 1.0 / 6.0 * (0.5f64).ln() + 0.5 * (1.5f64).ln();
        let hc = (2.0f64).ln();
        let hk = -(2.0 / 6.0 * (2.0f64 / 6.0).ln() + 4.0 / 6.0 * (4.0f64 / 6.0).ln());
        assert!((s.nmi - 2.0 * mi / (hc + hk)).abs() < 1e-12);
    }

    #[test]
    fn scores_ignore_how_clusters_are_numbered() {
        let truth = [0, 0, 1, 1, 2, 2, 2, 0, 1];
        let pred = [2, 2, 0, 0, 1, 1, 0, 2, 1];
        let perm = [1, 2, 0];
        let renamed: Vec<usize> = pred.iter().map(|&p| perm[p]).collect();
        let (a, b) = (cluster_scores(&truth, &pred).unwrap(), cluster_scores(&truth, &renamed).unwrap());
        assert_eq!((a.accuracy, a.purity), (b.accuracy, b.purity));
        assert!((a.nmi - b.nmi).abs() < 1e-12 && (a.ari - b.ari).abs() < 1e-12);
        // A perfect grouping under another numbering scores 1 everywhere.
        let p = cluster_scores(&truth, &truth.map(|t| perm[t])).unwrap();
        assert_eq!((p.accuracy, p.purity), (1.0, 1.0));
        assert!((p.nmi - 1.0).abs() < 1e-12 && (p.ari - 1.0).abs() < 1e-12);
        // More clusters than classes: each cluster pure (purity 1) but only 3 of 4 matched.
        let s = cluster_scores(&[0, 0, 1, 1], &[0, 1, 2, 2]).unwrap();
        assert_eq!((s.purity, s.accuracy), (1.0, 0.75));
    }

    #[test]
    fn silhouette_of_a_hand_worked_line() {
        // Points 0, 1 (cluster 0) and 4, 6 (cluster 1) on a line.
        let x = Points::new(4, 1, vec![0.0, 1.0, 4.0, 6.0]).unwrap();
        let s = silhouette_samples(&x, &[0, 0, 1, 1]).unwrap();
        // Row 0: a = 1, b = (4+6)/2 = 5 → 0.8. Row 2: a = 2, b = (4+3)/2 = 3.5 → 1.5/3.5.
        let want = [0.8, (4.0 - 1.0) / 4.0, 1.5 / 3.5, (5.5 - 2.0) / 5.5];
        for (g, w) in s.iter().zip(want) {
            assert!((g - w).abs() < 1e-12, "{s:?}");
        }
        assert!(silhouette(&x, &[0, 0, 0, 0]).is_err());
    }

    #[test]
    fn scalings_and_bad_points() {
        let x = Points::new(4, 2, vec![1.0, 10.0, 2.0, 10.0, 3.0, 10.0, 100.0, 10.0]).unwrap();
        let q = Scaler::fit(Scaling::Quantile, &x, 2).apply(&x);
        // Ranks of column 0: 1/8, 3/8, 5/8, 7/8 — the outlier 100 is just the top rank; a constant
        // column sits at the middle.
        assert_eq!((q.data[0], q.data[2], q.data[6]), (0.125, 0.375, 0.875));
        assert_eq!(q.data[1], 0.5);
        let s = Scaler::fit(Scaling::Standard, &x, 2).apply(&x);
        let mean0: f64 = (0..4).map(|i| s.data[i * 2]).sum::<f64>() / 4.0;
        assert!(mean0.abs() < 1e-12 && s.data[1] == 0.0);
        let e = Points::new(2, 1, vec![1.0, f64::NAN]).unwrap_err().to_string();
        assert!(e.contains("row 1") && e.contains("not finite"), "{e}");
        assert!(Points::new(2, 2, vec![1.0; 3]).is_err());
        assert!("zscore".parse::<Scaling>().unwrap_err().to_string().contains("expected none, standard"));
    }
}
