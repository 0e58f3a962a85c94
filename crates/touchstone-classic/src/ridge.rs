//! Ridge classifier with the regularisation strength chosen by efficient leave-one-out
//! cross-validation (what scikit-learn's `RidgeClassifierCV` does): targets are ±1 one-vs-all
//! codes, features standardised and centred (an intercept), and one eigendecomposition serves
//! every candidate α — of the Gram matrix X Xᵀ when there are fewer samples than features (the
//! ROCKET case), of Xᵀ X otherwise. Linear algebra on faer (no hand-rolled solver).

use crate::state::{expect_finite, State};
#[cfg(test)]
use faer::linalg::solvers::Solve;
use faer::{Accum, Mat, Par, Side};
use touchstone_data::{DataError, Result};

/// The α grid of `RidgeClassifierCV(alphas=np.logspace(-3, 3, 10))`, aeon's ROCKET default.
pub fn default_alphas() -> Vec<f64> {
    (0..10).map(|i| 10f64.powf(-3.0 + 6.0 * i as f64 / 9.0)).collect()
}

/// A multi-output linear model on standardised features with an intercept, its α chosen by
/// leave-one-out over the grid: the shared core of the classifier and the regressor.
#[derive(Debug, Clone)]
struct Linear {
    /// `[features × outputs]`, applied to standardised features.
    weights: Mat<f64>,
    intercept: Vec<f64>,
    mean: Vec<f64>,
    scale: Vec<f64>,
    alpha: f64,
}

impl Linear {
    /// `x`: `n` rows of `p` features (row-major); `y`: `n × outputs` targets (centred here).
    fn fit(x: &[f32], n: usize, p: usize, mut y: Mat<f64>, alphas: &[f64]) -> Result<Linear> {
        if n < 2 || x.len() != n * p || y.nrows() != n || alphas.is_empty() {
            return Err(DataError::invalid(format!("ridge: {n} samples × {p} features, {} targets: need at least 2 samples", y.nrows())));
        }
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            return Err(DataError::invalid(format!("ridge: feature {} of sample {} is not finite", i % p, i / p)));
        }
        // Standardise (mean, SD; constant features get scale 1) and centre the targets.
        let mut mean = vec![0f64; p];
        let mut scale = vec![0f64; p];
        for r in 0..n {
            for (j, m) in mean.iter_mut().enumerate() {
                *m += x[r * p + j] as f64 / n as f64;
            }
        }
        for r in 0..n {
            for j in 0..p {
                scale[j] += (x[r * p + j] as f64 - mean[j]).powi(2) / n as f64;
            }
        }
        for s in &mut scale {
            *s = if *s > 1e-24 { s.sqrt() } else { 1.0 };
        }
        let xs = Mat::<f64>::from_fn(n, p, |r, j| (x[r * p + j] as f64 - mean[j]) / scale[j]);
        let k = y.ncols();
        let ymean: Vec<f64> = (0..k).map(|c| (0..n).map(|r| y[(r, c)]).sum::<f64>() / n as f64).collect();
        for r in 0..n {
            for c in 0..k {
                y[(r, c)] -= ymean[c];
            }
        }
        let (_, alpha, weights) = if n <= p { dual(&xs, &y, alphas)? } else { primal(&xs, &y, alphas)? };
        // intercept: ȳ (x̄ is 0 after centring)
        Ok(Linear { weights, intercept: ymean, mean, scale, alpha })
    }

    fn decision(&self, f: &[f32]) -> Vec<f64> {
        // Standardise once, then one contiguous dot product per output column (indexing the
        // matrix element by element cost a tenth of a ROCKET query).
        let z: Vec<f64> = f.iter().zip(&self.mean).zip(&self.scale).map(|((&v, m), s)| (v as f64 - m) / s).collect();
        (0..self.weights.ncols())
            .map(|c| {
                let col = self.weights.col(c).try_as_col_major().expect("faer matrices are column-major").as_slice();
                self.intercept[c] + z.iter().zip(col).map(|(a, b)| a * b).sum::<f64>()
            })
            .collect()
    }

    fn n_params(&self) -> usize {
        self.weights.nrows() * self.weights.ncols() + self.intercept.len()
    }
}

impl Linear {
    fn parts(&self) -> crate::features::LinearParts {
        let (p, k) = (self.weights.nrows(), self.weights.ncols());
        crate::features::LinearParts {
            outputs: k,
            weights: (0..p).flat_map(|r| (0..k).map(move |c| (r, c))).map(|(r, c)| self.weights[(r, c)]).collect(),
            bias: self.intercept.clone(),
            mean: self.mean.clone(),
            scale: self.scale.clone(),
            arithmetic: crate::features::HeadArithmetic::F64,
            y_mean: 0.0,
            y_scale: 1.0,
        }
    }

    /// Writes the head under `{prefix}.*`: weights `[outputs × features]` (one output's
    /// weights contiguous), intercepts, the features' standardisation and α.
    fn save(&self, st: &mut State, prefix: &str) {
        let (p, k) = (self.weights.nrows(), self.weights.ncols());
        let w: Vec<f64> = (0..k).flat_map(|c| (0..p).map(move |r| (r, c))).map(|(r, c)| self.weights[(r, c)]).collect();
        st.put_f64_shaped(&format!("{prefix}.weights"), &[k, p], w);
        st.put_f64(&format!("{prefix}.intercept"), self.intercept.clone());
        st.put_f64(&format!("{prefix}.feature_mean"), self.mean.clone());
        st.put_f64(&format!("{prefix}.feature_scale"), self.scale.clone());
        st.put_f64(&format!("{prefix}.alpha"), vec![self.alpha]);
    }

    /// Reads a head of `outputs` outputs over `features` features.
    fn load(st: &State, prefix: &str, features: usize, outputs: usize) -> Result<Linear> {
        let name = |n: &str| format!("{prefix}.{n}");
        let w = st.f64_len(&name("weights"), outputs * features, "outputs × the transform's features")?;
        let intercept = st.f64_len(&name("intercept"), outputs, "one per output")?.to_vec();
        let mean = st.f64_len(&name("feature_mean"), features, "one per feature")?.to_vec();
        let scale = st.f64_len(&name("feature_scale"), features, "one per feature")?.to_vec();
        let alpha = st.scalar_f64(&name("alpha"))?;
        for (n, v) in [("weights", w), ("intercept", &intercept[..]), ("feature_mean", &mean[..]), ("feature_scale", &scale[..])] {
            expect_finite(&name(n), v)?;
        }
        if let Some(i) = scale.iter().position(|&s| s <= 0.0) {
            return Err(DataError::invalid(format!("tensor `{}`[{i}]: {}, expected a scale > 0", name("feature_scale"), scale[i])));
        }
        let weights = Mat::<f64>::from_fn(features, outputs, |r, c| w[c * features + r]);
        Ok(Linear { weights, intercept, mean, scale, alpha })
    }
}

/// `RidgeClassifierCV`: ±1 one-vs-all targets, the class of the largest decision value.
#[derive(Debug, Clone)]
pub struct RidgeClassifier {
    linear: Linear,
    /// Classes of the training set.
    pub n_classes: usize,
}

impl RidgeClassifier {
    /// `x`: `n` rows of `p` features (row-major), `labels` in `0..n_classes`.
    pub fn fit(x: &[f32], n: usize, p: usize, labels: &[usize], n_classes: usize, alphas: &[f64]) -> Result<RidgeClassifier> {
        if labels.len() != n {
            return Err(DataError::invalid(format!("ridge: {n} samples but {} labels", labels.len())));
        }
        let y = Mat::<f64>::from_fn(n, n_classes.max(2), |r, c| if labels[r] == c { 1.0 } else { -1.0 });
        Ok(RidgeClassifier { linear: Linear::fit(x, n, p, y, alphas)?, n_classes })
    }

    /// The regularisation strength leave-one-out cross-validation chose.
    pub fn alpha(&self) -> f64 {
        self.linear.alpha
    }

    /// Decision values of one feature vector.
    pub fn decision(&self, f: &[f32]) -> Vec<f64> {
        self.linear.decision(f)
    }

    /// Its numbers and arithmetic.
    pub fn parts(&self) -> crate::features::LinearParts {
        self.linear.parts()
    }

    /// Writes the head under `{prefix}.*`.
    pub fn save(&self, st: &mut State, prefix: &str) {
        self.linear.save(st, prefix);
    }

    /// Reads a head of `n_classes` classes over `features` features.
    pub fn load(st: &State, prefix: &str, features: usize, n_classes: usize) -> Result<RidgeClassifier> {
        Ok(RidgeClassifier { linear: Linear::load(st, prefix, features, n_classes.max(2))?, n_classes })
    }

    /// The class of the largest decision value.
    pub fn predict(&self, f: &[f32]) -> usize {
        let d = self.decision(f);
        (0..self.n_classes).max_by(|&a, &b| d[a].total_cmp(&d[b]).then(b.cmp(&a))).unwrap_or(0)
    }

    /// Learned weights and biases.
    pub fn n_params(&self) -> usize {
        self.linear.n_params()
    }
}

/// `RidgeCV` for one real target: the same features, standardisation and LOO α choice.
#[derive(Debug, Clone)]
pub struct RidgeRegressor {
    linear: Linear,
}

impl RidgeRegressor {
    /// `x`: `n` rows of `p` features (row-major), `y` the targets; α chosen from `alphas` by leave-one-out error.
    pub fn fit(x: &[f32], n: usize, p: usize, y: &[f64], alphas: &[f64]) -> Result<RidgeRegressor> {
        if y.len() != n {
            return Err(DataError::invalid(format!("ridge: {n} samples but {} targets", y.len())));
        }
        if let Some(i) = y.iter().position(|v| !v.is_finite()) {
            return Err(DataError::invalid(format!("ridge: target of sample {i} is not finite")));
        }
        Ok(RidgeRegressor { linear: Linear::fit(x, n, p, Mat::<f64>::from_fn(n, 1, |r, _| y[r]), alphas)? })
    }

    /// The regularisation strength leave-one-out cross-validation chose.
    pub fn alpha(&self) -> f64 {
        self.linear.alpha
    }

    /// Writes the head under `{prefix}.*`.
    pub fn save(&self, st: &mut State, prefix: &str) {
        self.linear.save(st, prefix);
    }

    /// Reads a head over `features` features.
    pub fn load(st: &State, prefix: &str, features: usize) -> Result<RidgeRegressor> {
        Ok(RidgeRegressor { linear: Linear::load(st, prefix, features, 1)? })
    }

    /// The predicted value of one feature vector.
    pub fn predict(&self, f: &[f32]) -> f64 {
        self.linear.decision(f)[0]
    }

    /// Its numbers and arithmetic.
    pub fn parts(&self) -> crate::features::LinearParts {
        self.linear.parts()
    }

    /// Learned weights and biases.
    pub fn n_params(&self) -> usize {
        self.linear.n_params()
    }
}

fn matmul(a: faer::MatRef<'_, f64>, b: faer::MatRef<'_, f64>) -> Mat<f64> {
    let mut out = Mat::<f64>::zeros(a.nrows(), b.ncols());
    faer::linalg::matmul::matmul(out.as_mut(), Accum::Replace, a, b, 1.0, Par::Seq);
    out
}

fn evd_err(e: impl std::fmt::Debug) -> DataError {
    DataError::invalid(format!("ridge: eigendecomposition failed: {e:?}"))
}

/// Sum of squared leave-one-out residuals over samples and targets, given each sample's residual
/// on the full fit and its hat-matrix diagonal.
fn loo_error(resid: &Mat<f64>, hat_diag: &[f64]) -> f64 {
    let mut e = 0.0;
    for r in 0..resid.nrows() {
        let d = (1.0 - hat_diag[r]).max(1e-12);
        for c in 0..resid.ncols() {
            e += (resid[(r, c)] / d).powi(2);
        }
    }
    e
}

/// n ≤ p: K = X Xᵀ = Q Λ Qᵀ; the fit is c = Q (Λ + α)⁻¹ Qᵀ y, ŷ = K c, W = Xᵀ c.
/// The LOO error of every α and the α with the smallest (the first of equals).
fn select_alpha(alphas: &[f64], mut loo: impl FnMut(f64) -> f64) -> (Vec<f64>, f64) {
    let errors: Vec<f64> = alphas.iter().map(|&a| loo(a)).collect();
    let best = (0..alphas.len()).fold(0, |b, i| if errors[i] < errors[b] { i } else { b });
    (errors, alphas[best])
}

/// Returns the LOO error of every α, the best α and the weights at it.
fn dual(x: &Mat<f64>, y: &Mat<f64>, alphas: &[f64]) -> Result<(Vec<f64>, f64, Mat<f64>)> {
    let n = x.nrows();
    let gram = matmul(x.as_ref(), x.transpose());
    let evd = gram.self_adjoint_eigen(Side::Lower).map_err(evd_err)?;
    let q = evd.U();
    let lam: Vec<f64> = (0..n).map(|i| evd.S().column_vector()[i].max(0.0)).collect();
    let qty = matmul(q.transpose(), y.as_ref());
    let (errors, a) = select_alpha(alphas, |a| {
        // H = Q Λ/(Λ+α) Qᵀ; residual = y − H y.
        let shrink: Vec<f64> = lam.iter().map(|l| l / (l + a)).collect();
        let hat_diag: Vec<f64> = (0..n).map(|r| (0..n).map(|j| q[(r, j)] * q[(r, j)] * shrink[j]).sum()).collect();
        let scaled = Mat::<f64>::from_fn(n, y.ncols(), |j, c| qty[(j, c)] * shrink[j]);
        let fitted = matmul(q, scaled.as_ref());
        let resid = Mat::<f64>::from_fn(n, y.ncols(), |r, c| y[(r, c)] - fitted[(r, c)]);
        loo_error(&resid, &hat_diag)
    });
    let coef = matmul(q, Mat::<f64>::from_fn(n, y.ncols(), |j, c| qty[(j, c)] / (lam[j] + a)).as_ref());
    Ok((errors, a, matmul(x.transpose(), coef.as_ref())))
}

/// n > p: C = Xᵀ X = V S Vᵀ; W = V (S + α)⁻¹ Vᵀ Xᵀ y; hat diagonal h_i = Σ_j (X V)_ij² / (s_j + α).
fn primal(x: &Mat<f64>, y: &Mat<f64>, alphas: &[f64]) -> Result<(Vec<f64>, f64, Mat<f64>)> {
    let (n, p) = (x.nrows(), x.ncols());
    let cov = matmul(x.transpose(), x.as_ref());
    let evd = cov.self_adjoint_eigen(Side::Lower).map_err(evd_err)?;
    let v = evd.U();
    let s: Vec<f64> = (0..p).map(|i| evd.S().column_vector()[i].max(0.0)).collect();
    let xv = matmul(x.as_ref(), v);
    let vtxty = matmul(xv.transpose(), y.as_ref());
    let (errors, a) = select_alpha(alphas, |a| {
        let hat_diag: Vec<f64> = (0..n).map(|r| (0..p).map(|j| xv[(r, j)] * xv[(r, j)] / (s[j] + a)).sum()).collect();
        let fitted = matmul(xv.as_ref(), Mat::<f64>::from_fn(p, y.ncols(), |j, c| vtxty[(j, c)] / (s[j] + a)).as_ref());
        let resid = Mat::<f64>::from_fn(n, y.ncols(), |r, c| y[(r, c)] - fitted[(r, c)]);
        loo_error(&resid, &hat_diag)
    });
    let w = matmul(v, Mat::<f64>::from_fn(p, y.ncols(), |j, c| vtxty[(j, c)] / (s[j] + a)).as_ref());
    Ok((errors, a, w))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn data(n: usize, p: usize, seed: u64) -> (Vec<f32>, Vec<usize>) {
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let labels: Vec<usize> = (0..n).map(|i| i % 3).collect();
        let x = (0..n * p).map(|i| r.random_range(-1.0f32..1.0) + if i % p < 3 && labels[i / p] == i % p { 1.5 } else { 0.0 }).collect();
        (x, labels)
    }

    /// Brute-force leave-one-out for one α: refit without each sample (primal normal equations).
    fn brute_loo(x: &[f32], n: usize, p: usize, labels: &[usize], a: f64) -> f64 {
        let m = RidgeClassifier::fit(x, n, p, labels, 3, &[a]).unwrap();
        let xs = Mat::<f64>::from_fn(n, p, |r, j| (x[r * p + j] as f64 - m.linear.mean[j]) / m.linear.scale[j]);
        let y = Mat::<f64>::from_fn(n, 3, |r, c| if labels[r] == c { 1.0 } else { -1.0 } - m.linear.intercept[c]);
        let mut e = 0.0;
        for out in 0..n {
            let keep: Vec<usize> = (0..n).filter(|&r| r != out).collect();
            let xk = Mat::<f64>::from_fn(n - 1, p, |r, j| xs[(keep[r], j)]);
            let yk = Mat::<f64>::from_fn(n - 1, 3, |r, c| y[(keep[r], c)]);
            let mut c = matmul(xk.transpose(), xk.as_ref());
            for j in 0..p {
                c[(j, j)] += a;
            }
            let rhs = matmul(xk.transpose(), yk.as_ref());
            let w = c.llt(Side::Lower).unwrap().solve(rhs.as_ref());
            for k in 0..3 {
                let pred: f64 = (0..p).map(|j| xs[(out, j)] * w[(j, k)]).sum();
                e += (y[(out, k)] - pred).powi(2);
            }
        }
        e
    }

    #[test]
    fn closed_form_loo_matches_refitting_and_both_forms_agree() {
        // The closed form equals refitting without each sample when the intercept is held at the
        // full-data mean (as scikit-learn's GCV does); check both forms, on both sides of n = p.
        for (n, p) in [(30, 8), (12, 40)] {
            let (x, labels) = data(n, p, 1);
            let m = RidgeClassifier::fit(&x, n, p, &labels, 3, &[0.5]).unwrap();
            let xs = Mat::<f64>::from_fn(n, p, |r, j| (x[r * p + j] as f64 - m.linear.mean[j]) / m.linear.scale[j]);
            let y = Mat::<f64>::from_fn(n, 3, |r, c| if labels[r] == c { 1.0 } else { -1.0 } - m.linear.intercept[c]);
            let (e_dual, _, w_dual) = dual(&xs, &y, &[0.5]).unwrap();
            let (e_primal, _, w_primal) = primal(&xs, &y, &[0.5]).unwrap();
            for j in 0..p {
                for c in 0..3 {
                    assert!((w_dual[(j, c)] - w_primal[(j, c)]).abs() < 1e-8, "dual and primal weights differ");
                }
            }
            let brute = brute_loo(&x, n, p, &labels, 0.5);
            for (form, e) in [("dual", e_dual[0]), ("primal", e_primal[0])] {
                assert!((e - brute).abs() < 1e-6 * brute, "{form} LOO error {e} vs refits {brute} (n {n}, p {p})");
            }
        }
    }

    #[test]
    fn separable_classes_are_learned_and_bad_input_is_refused() {
        let (x, labels) = data(60, 10, 2);
        let m = RidgeClassifier::fit(&x, 60, 10, &labels, 3, &default_alphas()).unwrap();
        let correct = (0..60).filter(|&r| m.predict(&x[r * 10..(r + 1) * 10]) == labels[r]).count();
        assert!(correct >= 55, "{correct}/60");
        let mut bad = x.clone();
        bad[17] = f32::NAN;
        let e = RidgeClassifier::fit(&bad, 60, 10, &labels, 3, &default_alphas()).unwrap_err().to_string();
        assert!(e.contains("feature 7 of sample 1"), "{e}");
    }

    #[test]
    fn the_regressor_recovers_a_linear_target() {
        let (x, _) = data(80, 6, 3);
        let y: Vec<f64> = (0..80).map(|r| 3.0 * x[r * 6] as f64 - 2.0 * x[r * 6 + 4] as f64 + 10.0).collect();
        let m = RidgeRegressor::fit(&x, 80, 6, &y, &default_alphas()).unwrap();
        let worst = (0..80).map(|r| (m.predict(&x[r * 6..(r + 1) * 6]) - y[r]).abs()).fold(0.0, f64::max);
        // The smallest α of the grid (1e-3) barely shrinks: exact up to that bias.
        assert!(m.alpha() <= 1e-2 && worst < 0.01, "alpha {} worst error {worst}", m.alpha());
        assert!(RidgeRegressor::fit(&x, 80, 6, &y[..79], &default_alphas()).is_err());
    }
}
