//! Agglomerative clustering: kodama's linkage (average, or Ward on Euclidean distances), the
//! dendrogram cut where `k` clusters remain.

use super::{check_k, condensed_distances, Clustering, FitClusters, Points};
use touchstone_data::Result;

/// How agglomerative clustering measures the distance between two clusters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Linkage {
    /// The mean distance between their members (UPGMA).
    Average,
    /// The increase in within-cluster variance if they merged.
    Ward,
}

/// Bottom-up hierarchical clustering, cut at `k` clusters.
#[derive(Debug, Clone, Copy)]
pub struct Agglomerative {
    /// The distance between clusters it merges by.
    pub linkage: Linkage,
}

impl FitClusters for Agglomerative {
    fn fit_clusters(&self, x: &Points, k: usize, _seed: u64) -> Result<Clustering> {
        check_k(x, k, "agglomerative")?;
        let labels = cut(x, k, self.linkage);
        Ok(Clustering::from_labels(x, labels, k))
    }
}

/// Labels `0..k` from the first `n − k` merges of the linkage of `x`'s rows.
pub(crate) fn cut(x: &Points, k: usize, linkage: Linkage) -> Vec<usize> {
    let n = x.n;
    if n == 1 {
        return vec![0];
    }
    let mut d = condensed_distances(x);
    let method = match linkage {
        Linkage::Average => kodama::Method::Average,
        Linkage::Ward => kodama::Method::Ward,
    };
    let dend = kodama::linkage(&mut d, n, method);
    // Union-find over observations; step s creates cluster n + s from cluster1 and cluster2.
    let mut parent: Vec<usize> = (0..2 * n).collect();
    fn find(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    for (s, step) in dend.steps().iter().take(n - k).enumerate() {
        let (a, b) = (find(&mut parent, step.cluster1), find(&mut parent, step.cluster2));
        parent[a] = n + s;
        parent[b] = n + s;
    }
    // Number clusters by first appearance, so labels are stable.
    let mut ids = std::collections::HashMap::new();
    (0..n)
        .map(|i| {
            let r = find(&mut parent, i);
            let next = ids.len();
            *ids.entry(r).or_insert(next)
        })
        .collect()
}
