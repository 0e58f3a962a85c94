//! Truncated SVD (faer's thin SVD): rows projected on the top right singular vectors, as the
//! thesis reduces inputs before its baselines. Not centred (as scikit-learn's TruncatedSVD);
//! standardised inputs are centred already.

use super::Points;
use faer::Mat;
use touchstone_data::{DataError, Result};

/// A truncated singular value decomposition (the dimension reduction in front of the classical clusterers), fitted on uncentred rows.
#[derive(Debug, Clone)]
pub struct TruncatedSvd {
    /// `d × dims`, column j the j-th right singular vector.
    components: Mat<f64>,
    /// Fraction of the total squared norm each kept component carries.
    pub explained: Vec<f64>,
}

impl TruncatedSvd {
    /// Keeps the `dims` leading right singular vectors of `x` (1 ≤ `dims` ≤ min(n, d)).
    pub fn fit(x: &Points, dims: usize) -> Result<TruncatedSvd> {
        if dims == 0 || dims > x.d.min(x.n) {
            return Err(DataError::invalid(format!("truncated SVD to {dims} dimensions: expected 1..={}", x.d.min(x.n))));
        }
        let a = Mat::from_fn(x.n, x.d, |i, j| x.data[i * x.d + j]);
        let svd = a.thin_svd().map_err(|e| DataError::invalid(format!("truncated SVD did not converge: {e:?}")))?;
        let s: Vec<f64> = (0..x.d.min(x.n)).map(|i| svd.S()[i]).collect();
        let total: f64 = s.iter().map(|v| v * v).sum::<f64>().max(1e-300);
        let v = svd.V();
        Ok(TruncatedSvd { components: Mat::from_fn(x.d, dims, |i, j| v[(i, j)]), explained: s[..dims].iter().map(|v| v * v / total).collect() })
    }

    /// `x`'s rows projected onto the kept components (`x` must have the fitted width).
    pub fn transform(&self, x: &Points) -> Result<Points> {
        if x.d != self.components.nrows() {
            return Err(DataError::invalid(format!("truncated SVD fitted on {} features, given {}", self.components.nrows(), x.d)));
        }
        let k = self.components.ncols();
        let mut out = vec![0.0; x.n * k];
        for i in 0..x.n {
            let r = x.row(i);
            for j in 0..k {
                out[i * k + j] = r.iter().enumerate().map(|(f, v)| v * self.components[(f, j)]).sum();
            }
        }
        Points::new(x.n, k, out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_the_plane_the_data_lies_in() {
        // Rows in the span of (1,1,0)/√2 and (0,0,1): two components carry everything and the
        // projection keeps all pairwise distances.
        let rows = [[1.0, 1.0, 2.0], [2.0, 2.0, -1.0], [-3.0, -3.0, 0.5], [0.5, 0.5, 4.0]];
        let x = Points::new(4, 3, rows.iter().flatten().copied().collect()).unwrap();
        let svd = TruncatedSvd::fit(&x, 2).unwrap();
        assert!((svd.explained.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        let y = svd.transform(&x).unwrap();
        for i in 0..4 {
            for j in 0..4 {
                assert!((x.sq_dist(i, x.row(j)) - y.sq_dist(i, y.row(j))).abs() < 1e-9);
            }
        }
        assert!(TruncatedSvd::fit(&x, 4).is_err());
    }
}
