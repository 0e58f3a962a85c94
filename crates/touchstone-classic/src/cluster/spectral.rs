//! Spectral clustering (Ng, Jordan, Weiss 2001): an affinity matrix (RBF kernel, or the
//! symmetrised k-nearest-neighbour graph), its normalised form D^-1/2 A D^-1/2, the
//! eigenvectors of the k largest eigenvalues (faer's symmetric eigendecomposition), rows
//! normalised to unit length, k-means on them.

use super::{check_k, Clustering, FitClusters, KMeans, Points};
use faer::{Mat, Side};
use touchstone_data::{DataError, Result};

/// The similarity graph spectral clustering partitions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Affinity {
    /// exp(−γ‖x − y‖²); `None`: γ = 1 / median squared distance (scale-free).
    Rbf(Option<f64>),
    /// 1 between a row and each of its k nearest neighbours, symmetrised (A + Aᵀ) / 2.
    NearestNeighbours(usize),
}

/// Spectral clustering: k-means on the leading eigenvectors of the normalised graph Laplacian.
#[derive(Debug, Clone, Copy)]
pub struct Spectral {
    /// The similarity graph.
    pub affinity: Affinity,
    /// The k-means run on the spectral embedding.
    pub kmeans: KMeans,
}

impl Default for Spectral {
    fn default() -> Self {
        Spectral { affinity: Affinity::Rbf(None), kmeans: KMeans::default() }
    }
}

fn sq_distances(x: &Points) -> Vec<f64> {
    let n = x.n;
    let mut d = vec![0.0; n * n];
    for i in 0..n {
        for j in i + 1..n {
            let v = x.sq_dist(j, x.row(i));
            d[i * n + j] = v;
            d[j * n + i] = v;
        }
    }
    d
}

impl Spectral {
    /// The n × k spectral embedding (rows unit length).
    pub fn embed(&self, x: &Points, k: usize) -> Result<Points> {
        let n = x.n;
        let d2 = sq_distances(x);
        let mut a = Mat::<f64>::zeros(n, n);
        match self.affinity {
            Affinity::Rbf(gamma) => {
                let gamma = match gamma {
                    Some(g) if g > 0.0 => g,
                    Some(g) => return Err(DataError::invalid(format!("spectral: RBF γ must be positive, got {g}"))),
                    None => {
                        let mut off: Vec<f64> = (0..n)
                            .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
                            .step_by(((n * n) / 2_000_000).max(1))
                            .map(|(i, j)| d2[i * n + j])
                            .collect();
                        off.sort_by(f64::total_cmp);
                        1.0 / off.get(off.len() / 2).copied().filter(|m| *m > 0.0).unwrap_or(1.0)
                    }
                };
                for i in 0..n {
                    for j in 0..n {
                        a[(i, j)] = (-gamma * d2[i * n + j]).exp();
                    }
                }
            }
            Affinity::NearestNeighbours(m) => {
                if m == 0 || m >= n {
                    return Err(DataError::invalid(format!("spectral: {m} neighbours for {n} rows")));
                }
                for i in 0..n {
                    let mut idx: Vec<usize> = (0..n).filter(|&j| j != i).collect();
                    idx.select_nth_unstable_by(m - 1, |&p, &q| d2[i * n + p].total_cmp(&d2[i * n + q]));
                    for &j in &idx[..m] {
                        a[(i, j)] += 0.5;
                        a[(j, i)] += 0.5;
                    }
                }
            }
        }
        drop(d2);
        // Normalise in place: one n × n matrix, not two.
        let inv_sqrt: Vec<f64> = (0..n).map(|i| (0..n).map(|j| a[(i, j)]).sum::<f64>()).map(|v| if v > 0.0 { 1.0 / v.sqrt() } else { 0.0 }).collect();
        for j in 0..n {
            for i in 0..n {
                a[(i, j)] *= inv_sqrt[i] * inv_sqrt[j];
            }
        }
        let eig = a.self_adjoint_eigen(Side::Lower).map_err(|e| DataError::invalid(format!("spectral: eigendecomposition failed: {e:?}")))?;
        // Eigenvalues ascend: the last k columns.
        let u = eig.U();
        let mut data = vec![0.0; n * k];
        for i in 0..n {
            let row = &mut data[i * k..(i + 1) * k];
            for (c, v) in row.iter_mut().enumerate() {
                *v = u[(i, n - 1 - c)];
            }
            let norm = row.iter().map(|v| v * v).sum::<f64>().sqrt();
            if norm > 0.0 {
                row.iter_mut().for_each(|v| *v /= norm);
            }
        }
        Points::new(n, k, data)
    }
}

impl FitClusters for Spectral {
    fn fit_clusters(&self, x: &Points, k: usize, seed: u64) -> Result<Clustering> {
        check_k(x, k, "spectral")?;
        let e = self.embed(x, k)?;
        let labels = self.kmeans.fit_clusters(&e, k, seed)?.labels;
        Ok(Clustering::from_labels(x, labels, k))
    }
}
