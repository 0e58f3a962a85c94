//! 2-D t-SNE for the embedding plots: bhtsne's Barnes-Hut t-SNE, started from a seeded random
//! layout (the crate's own start is unseeded) so the same seed draws the same picture.

use rand::SeedableRng;
use rand_distr_free_normal::normal;
use touchstone_data::clustering::Points;
use touchstone_data::{DataError, Result};

/// Box–Muller normal draws (rand 0.9 has no normal distribution without rand_distr).
mod rand_distr_free_normal {
    use rand::Rng;
    pub fn normal(rng: &mut impl Rng) -> f64 {
        let (u1, u2): (f64, f64) = (rng.random_range(1e-12..1.0), rng.random_range(0.0..1.0));
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// A 2-D embedding of `x`'s rows (perplexity 30, or less for small sets; 1000 iterations).
pub fn tsne_2d(x: &Points, seed: u64) -> Result<Points> {
    if x.n < 4 {
        return Err(DataError::invalid(format!("t-SNE needs at least 4 rows, got {}", x.n)));
    }
    let rows: Vec<Vec<f32>> = (0..x.n).map(|i| x.row(i).iter().map(|&v| v as f32).collect()).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let start: Vec<f32> = (0..2 * x.n).map(|_| (normal(&mut rng) * 1e-4) as f32).collect();
    let perplexity = 30.0f32.min((x.n as f32 - 1.0) / 3.0 - 1e-3);
    // On one thread: bhtsne sums its gradients in rayon reductions whose grouping follows the
    // work stealing, so on two or more threads the same seed drew (slightly) different layouts.
    let pool =
        rayon::ThreadPoolBuilder::new().num_threads(1).build().map_err(|e| DataError::invalid(format!("t-SNE: cannot start its thread: {e}")))?;
    let y = pool.install(|| {
        let mut t: bhtsne::tSNE<f32, Vec<f32>> = bhtsne::tSNE::new(&rows);
        t.perplexity(perplexity).epochs(1000).initial_embedding(start);
        t.barnes_hut(0.5, |a: &Vec<f32>, b: &Vec<f32>| a.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum::<f32>().sqrt());
        t.embedding()
    });
    Points::new(x.n, 2, y.into_iter().map(|v| v as f64).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn separated_blobs_stay_apart_and_the_seed_fixes_the_layout() {
        let (x, truth) = crate::cluster::tests::blobs(3, 30, 10, 15.0, 2);
        let y = tsne_2d(&x, 4).unwrap();
        // Every point is nearer its own blob's 2-D centre than any other blob's.
        let centres = y.cluster_means(&truth, 3);
        assert_eq!(y.nearest(&centres), truth);
        // The same layout again, also when called from a pool of several threads.
        assert_eq!(y, tsne_2d(&x, 4).unwrap());
        let pool = rayon::ThreadPoolBuilder::new().num_threads(4).build().unwrap();
        assert_eq!(y, pool.install(|| tsne_2d(&x, 4).unwrap()));
    }
}
