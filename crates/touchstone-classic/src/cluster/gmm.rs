//! Gaussian mixture (EM, full covariance, k-means initialisation) from linfa-clustering.

use super::{check_k, to_array, Clustering, FitClusters, Points};
use linfa::prelude::{Fit, Predict};
use linfa::DatasetBase;
use linfa_clustering::{GaussianMixtureModel, GmmCovarType, GmmInitMethod};
use rand_xoshiro::rand_core::SeedableRng;
use rand_xoshiro::Xoshiro256Plus;
use touchstone_data::{DataError, Result};

/// A Gaussian mixture with full covariances, fitted by expectation–maximisation from k-means++ starts.
#[derive(Debug, Clone, Copy)]
pub struct GaussianMixture {
    /// Fits from independent starts; the one of highest likelihood is kept.
    pub restarts: u64,
    /// Most EM iterations per start.
    pub max_iterations: u64,
    /// Stops a start when the mean log-likelihood gains less than this.
    pub tolerance: f64,
    /// Added to every covariance diagonal: with ~100 readings per cluster in 72 dimensions a
    /// full covariance is near-singular without it.
    pub reg_covariance: f64,
}

impl Default for GaussianMixture {
    fn default() -> Self {
        GaussianMixture { restarts: 1, max_iterations: 100, tolerance: 1e-3, reg_covariance: 1e-3 }
    }
}

impl FitClusters for GaussianMixture {
    fn fit_clusters(&self, x: &Points, k: usize, seed: u64) -> Result<Clustering> {
        check_k(x, k, "gmm")?;
        let a = to_array(x);
        let ds = DatasetBase::from(a.clone());
        let model = GaussianMixtureModel::params_with_rng(k, Xoshiro256Plus::seed_from_u64(seed))
            .covariance_type(GmmCovarType::Full)
            .init_method(GmmInitMethod::KMeans)
            .n_runs(self.restarts.max(1))
            .max_n_iterations(self.max_iterations)
            .tolerance(self.tolerance)
            .reg_covariance(self.reg_covariance)
            .fit(&ds)
            .map_err(|e| DataError::invalid(format!("gmm: {e} (try a larger covariance regularisation or fewer SVD dimensions)")))?;
        let labels = model.predict(&a).to_vec();
        Ok(Clustering::from_labels(x, labels, k))
    }
}
