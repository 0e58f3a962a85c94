//! Classical clustering baselines (thesis section 5.2), each a [`FitClusters`] value:
//! k-means and Gaussian mixtures (linfa-clustering), agglomerative average linkage and Ward
//! (kodama), BIRCH and spectral clustering (ours, on faer: the one crate that offers them,
//! ferrolearn-cluster 0.5, needs a system BLAS and has a flat CF list for BIRCH and RBF-only
//! spectral clustering by its own account), plus truncated SVD to reduce inputs first.

mod birch;
mod gmm;
mod kmeans;
mod linkage;
mod spectral;
mod svd;

pub use birch::Birch;
pub use gmm::GaussianMixture;
pub use kmeans::KMeans;
pub use linkage::{Agglomerative, Linkage};
pub use spectral::{Affinity, Spectral};
pub use svd::TruncatedSvd;
pub use touchstone_data::clustering::{Clustering, FitClusters, Points};

use ndarray016 as nd;
use touchstone_data::{DataError, Result};

/// Points as the ndarray 0.16 matrix linfa takes.
pub(crate) fn to_array(x: &Points) -> nd::Array2<f64> {
    nd::Array2::from_shape_vec((x.n, x.d), x.data.clone()).expect("Points keeps n × d values")
}

pub(crate) fn check_k(x: &Points, k: usize, method: &str) -> Result<()> {
    if k < 1 || k > x.n {
        return Err(DataError::invalid(format!("{method}: {k} clusters for {} rows: expected 1 ≤ clusters ≤ rows", x.n)));
    }
    Ok(())
}

/// Condensed Euclidean distance matrix (upper triangle, row by row), as kodama takes.
pub(crate) fn condensed_distances(x: &Points) -> Vec<f64> {
    let mut out = Vec::with_capacity(x.n * x.n.saturating_sub(1) / 2);
    for i in 0..x.n {
        for j in i + 1..x.n {
            out.push(x.sq_dist(j, x.row(i)).sqrt());
        }
    }
    out
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// `k` Gaussian blobs of `per` points in `d` dimensions, centres `spread` apart on average;
    /// returns the points and their true blob.
    pub fn blobs(k: usize, per: usize, d: usize, spread: f64, seed: u64) -> (Points, Vec<usize>) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let centres: Vec<Vec<f64>> = (0..k).map(|_| (0..d).map(|_| rng.random_range(-spread..spread)).collect()).collect();
        let (mut data, mut truth) = (Vec::new(), Vec::new());
        for i in 0..k * per {
            let c = i % k;
            truth.push(c);
            for j in 0..d {
                // Box–Muller normal noise, SD 1.
                let (u1, u2): (f64, f64) = (rng.random_range(1e-12..1.0), rng.random_range(0.0..1.0));
                data.push(centres[c][j] + (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos());
            }
        }
        (Points::new(k * per, d, data).unwrap(), truth)
    }

    /// Every method finds well-separated blobs exactly (up to numbering), and is deterministic.
    #[test]
    fn every_method_recovers_separated_blobs() {
        let (x, truth) = blobs(5, 40, 8, 12.0, 3);
        let methods: Vec<(&str, Box<dyn FitClusters>)> = vec![
            ("kmeans", Box::new(KMeans::default())),
            ("gmm", Box::new(GaussianMixture::default())),
            ("agglomerative", Box::new(Agglomerative { linkage: Linkage::Average })),
            ("ward", Box::new(Agglomerative { linkage: Linkage::Ward })),
            ("birch", Box::new(Birch::default())),
            ("spectral-rbf", Box::new(Spectral::default())),
            ("spectral-knn", Box::new(Spectral { affinity: Affinity::NearestNeighbours(10), ..Spectral::default() })),
        ];
        for (name, m) in methods {
            let c = m.fit_clusters(&x, 5, 1).unwrap();
            let s = touchstone_data::clustering::cluster_scores(&truth, &c.labels).unwrap();
            assert_eq!(s.accuracy, 1.0, "{name}: {s:?}");
            assert_eq!(c.labels, m.fit_clusters(&x, 5, 1).unwrap().labels, "{name} is not deterministic");
            // New points go to their blob's cluster.
            assert_eq!(c.assign(&x).unwrap(), c.labels, "{name}");
        }
    }

    #[test]
    fn bad_cluster_counts_are_errors() {
        let (x, _) = blobs(2, 5, 2, 5.0, 1);
        for k in [0, 11] {
            let e = KMeans::default().fit_clusters(&x, k, 0).unwrap_err().to_string();
            assert!(e.contains("expected 1 ≤ clusters ≤ rows"), "{e}");
        }
    }
}
