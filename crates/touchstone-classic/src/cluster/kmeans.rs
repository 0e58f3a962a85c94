//! k-means (Lloyd, k-means++ initialisation, best of several restarts by inertia) from
//! linfa-clustering.

use super::{check_k, to_array, Clustering, FitClusters, Points};
use linfa::prelude::{Fit, Predict};
use linfa::DatasetBase;
use rand_xoshiro::rand_core::SeedableRng;
use rand_xoshiro::Xoshiro256Plus;
use touchstone_data::{DataError, Result};

/// k-means (Lloyd's iterations from k-means++ starts).
#[derive(Debug, Clone, Copy)]
pub struct KMeans {
    /// Fits from independent starts; the one of lowest inertia is kept.
    pub restarts: usize,
    /// Most Lloyd iterations per start.
    pub max_iterations: u64,
    /// Stops a start when the centroids move less than this (relative to the data's scale).
    pub tolerance: f64,
}

impl Default for KMeans {
    fn default() -> Self {
        KMeans { restarts: 10, max_iterations: 300, tolerance: 1e-4 }
    }
}

impl FitClusters for KMeans {
    fn fit_clusters(&self, x: &Points, k: usize, seed: u64) -> Result<Clustering> {
        check_k(x, k, "k-means")?;
        let a = to_array(x);
        let ds = DatasetBase::from(a.clone());
        let model = linfa_clustering::KMeans::params_with_rng(k, Xoshiro256Plus::seed_from_u64(seed))
            .n_runs(self.restarts.max(1))
            .max_n_iterations(self.max_iterations)
            .tolerance(self.tolerance)
            .fit(&ds)
            .map_err(|e| DataError::invalid(format!("k-means: {e}")))?;
        let labels = model.predict(&a).to_vec();
        let c = model.centroids();
        let centroids = Points { n: k, d: x.d, data: c.iter().copied().collect() };
        Ok(Clustering { labels, centroids, embedding: None })
    }
}
