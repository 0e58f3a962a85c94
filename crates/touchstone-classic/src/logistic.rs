//! Softmax (multinomial logistic) regression trained by minibatch Adam — and least squares
//! trained the same way, for real targets: the head the ROCKET and
//! MiniROCKET authors use instead of the cross-validated ridge once there are more than about
//! 10,000 training series (Dempster et al. 2020, §4.3; their `softmax.py`): zero-initialised
//! weights on standardised features, Adam, the learning rate halved when the validation loss
//! stops falling, early stopping with the best epoch's weights restored.
//!
//! Why not the ridge: its leave-one-out solve over p ≈ 10,000 features costs n·p² plus a p × p
//! eigendecomposition (517 s at n = 25,000 on one core); an epoch here costs 6·n·p·k flops.
//! Written here on faer's matrix products: no maintained crate trains a softmax head on
//! in-memory f32 features with this recipe (linfa-logistic is L-BFGS on f64 ndarrays, a full
//! copy of the 1 GB feature matrix and many passes over it).

use crate::state::{expect_finite, State};
use faer::{Accum, Mat, MatRef, Par};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use touchstone_data::{DataError, Result};

/// The training recipe of both Adam-trained heads (softmax and least squares).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamHeadConfig {
    /// Adam's initial step (PyTorch's default, as the reference code).
    pub learning_rate: f32,
    /// Series per Adam step.
    pub batch: usize,
    /// Most epochs.
    pub max_epochs: usize,
    /// Epochs without a better validation loss before the learning rate is halved.
    pub lr_patience: usize,
    /// Epochs without a better validation loss before training stops.
    pub patience: usize,
    /// Series held out for the validation loss (at most a tenth of the set).
    pub validation: usize,
    /// Seeds the initial weights, the shuffles and the validation draw.
    pub seed: u64,
}

impl Default for AdamHeadConfig {
    fn default() -> Self {
        AdamHeadConfig { learning_rate: 1e-3, batch: 256, max_epochs: 100, lr_patience: 2, patience: 5, validation: 2048, seed: 0 }
    }
}

/// A fitted softmax head on standardised features.
#[derive(Debug, Clone)]
pub struct SoftmaxClassifier {
    linear: AdamLinear,
    /// Classes of the training set.
    pub n_classes: usize,
}

/// Least squares trained the same way, for a real target (standardised inside): the regression
/// head of ROCKET and MiniROCKET above 10,000 series, where the ridge's solve is as slow as for
/// classes.
#[derive(Debug, Clone)]
pub struct AdamRegressor {
    linear: AdamLinear,
    y_mean: f64,
    y_scale: f64,
}

/// What the head learns: classes (softmax cross-entropy) or one standardised real target
/// (half the squared error).
#[derive(Clone, Copy)]
enum Targets<'a> {
    Classes(&'a [usize], usize),
    Values(&'a [f32]),
}

impl Targets<'_> {
    fn outputs(&self) -> usize {
        match self {
            Targets::Classes(_, k) => (*k).max(2),
            Targets::Values(_) => 1,
        }
    }

    /// The loss summed over `rows`, turning `out` (their outputs, row-major) into the gradient
    /// of that sum with respect to them.
    fn loss_and_gradient(&self, out: &mut [f32], rows: &[usize]) -> f64 {
        match self {
            Targets::Classes(labels, k) => softmax_cross_entropy(out, (*k).max(2), rows.iter().map(|&r| labels[r])),
            Targets::Values(y) => out
                .iter_mut()
                .zip(rows)
                .map(|(o, &r)| {
                    *o -= y[r];
                    0.5 * (*o as f64).powi(2)
                })
                .sum(),
        }
    }
}

/// A linear map of standardised features fitted by [`fit_adam`]; the epochs it ran and the one
/// whose weights it kept (1-based).
#[derive(Debug, Clone)]
struct AdamLinear {
    /// `[features × outputs]`, applied to standardised features.
    weights: Mat<f32>,
    bias: Vec<f32>,
    mean: Vec<f32>,
    scale: Vec<f32>,
    epochs_run: usize,
    best_epoch: usize,
}

impl AdamLinear {
    fn outputs(&self, f: &[f32]) -> Vec<f64> {
        let mut out: Vec<f64> = self.bias.iter().map(|&b| b as f64).collect();
        let z: Vec<f32> = f.iter().zip(&self.mean).zip(&self.scale).map(|((&v, m), s)| (v - m) / s).collect();
        for (c, o) in out.iter_mut().enumerate() {
            let col = self.weights.col(c).try_as_col_major().expect("faer matrices are column-major").as_slice();
            *o += z.iter().zip(col).map(|(a, b)| (a * b) as f64).sum::<f64>();
        }
        out
    }

    fn n_params(&self) -> usize {
        self.weights.nrows() * self.weights.ncols() + self.bias.len()
    }

    fn parts(&self, y_mean: f64, y_scale: f64) -> crate::features::LinearParts {
        let (p, k) = (self.weights.nrows(), self.weights.ncols());
        let wide = |v: &[f32]| v.iter().map(|&x| x as f64).collect();
        crate::features::LinearParts {
            outputs: k,
            weights: (0..p).flat_map(|r| (0..k).map(move |c| (r, c))).map(|(r, c)| self.weights[(r, c)] as f64).collect(),
            bias: wide(&self.bias),
            mean: wide(&self.mean),
            scale: wide(&self.scale),
            arithmetic: crate::features::HeadArithmetic::F32Products,
            y_mean,
            y_scale,
        }
    }
}

impl AdamLinear {
    /// Writes the head under `{prefix}.*`: weights `[outputs × features]`, biases, the
    /// features' standardisation, and the epochs run and kept.
    fn save(&self, st: &mut State, prefix: &str) {
        let (p, k) = (self.weights.nrows(), self.weights.ncols());
        let w: Vec<f32> = (0..k).flat_map(|c| (0..p).map(move |r| (r, c))).map(|(r, c)| self.weights[(r, c)]).collect();
        st.put_f32_shaped(&format!("{prefix}.weights"), &[k, p], w);
        st.put_f32(&format!("{prefix}.bias"), self.bias.clone());
        st.put_f32(&format!("{prefix}.feature_mean"), self.mean.clone());
        st.put_f32(&format!("{prefix}.feature_scale"), self.scale.clone());
        st.put_usize(&format!("{prefix}.epochs_run_best"), [self.epochs_run, self.best_epoch]);
    }

    /// Reads a head of `outputs` outputs over `features` features.
    fn load(st: &State, prefix: &str, features: usize, outputs: usize) -> Result<AdamLinear> {
        let name = |n: &str| format!("{prefix}.{n}");
        let w = st.f32_len(&name("weights"), outputs * features, "outputs × the transform's features")?;
        let bias = st.f32_len(&name("bias"), outputs, "one per output")?.to_vec();
        let mean = st.f32_len(&name("feature_mean"), features, "one per feature")?.to_vec();
        let scale = st.f32_len(&name("feature_scale"), features, "one per feature")?.to_vec();
        let epochs = st.usizes_len(&name("epochs_run_best"), 2, "epochs run, best epoch")?;
        for (n, v) in [("weights", w), ("bias", &bias[..]), ("feature_mean", &mean[..]), ("feature_scale", &scale[..])] {
            expect_finite(&name(n), v)?;
        }
        if let Some(i) = scale.iter().position(|&s| s <= 0.0) {
            return Err(DataError::invalid(format!("tensor `{}`[{i}]: {}, expected a scale > 0", name("feature_scale"), scale[i])));
        }
        let weights = Mat::<f32>::from_fn(features, outputs, |r, c| w[c * features + r]);
        Ok(AdamLinear { weights, bias, mean, scale, epochs_run: epochs[0], best_epoch: epochs[1] })
    }
}

/// Cross-entropy of `logits` (row-major `rows × k`) against `labels`, summed over the rows,
/// turning each row into
/// the gradient of the summed loss with respect to the logits (softmax − one-hot) in place.
fn softmax_cross_entropy(logits: &mut [f32], k: usize, labels: impl Iterator<Item = usize>) -> f64 {
    let mut loss = 0.0f64;
    for (row, label) in logits.chunks_exact_mut(k).zip(labels) {
        let m = row.iter().copied().fold(f32::MIN, f32::max);
        let mut sum = 0.0f32;
        for v in row.iter_mut() {
            *v = (*v - m).exp();
            sum += *v;
        }
        loss += -((row[label] / sum).max(1e-30) as f64).ln();
        for v in row.iter_mut() {
            *v /= sum;
        }
        row[label] -= 1.0;
    }
    loss
}

/// `out (rows × k, row-major) = x_rows · w + bias`.
fn logits_of(x: MatRef<'_, f32>, w: &Mat<f32>, bias: &[f32], out: &mut Vec<f32>) {
    let (rows, k) = (x.nrows(), w.ncols());
    out.clear();
    out.extend((0..rows).flat_map(|_| bias.iter().copied()));
    let dst = faer::MatMut::from_row_major_slice_mut(out.as_mut_slice(), rows, k);
    faer::linalg::matmul::matmul(dst, Accum::Add, x, w.as_ref(), 1.0f32, Par::Seq);
}

/// Checks the inputs, standardises `x` in place (training statistics, f64 sums; constant
/// features get scale 1) and trains the linear map by minibatch Adam on all but a random
/// validation hold-out, keeping the weights of the epoch with the lowest validation loss.
fn fit_adam(what: &str, mut x: Vec<f32>, n: usize, p: usize, targets: Targets<'_>, cfg: &AdamHeadConfig) -> Result<AdamLinear> {
    if n < 2 || x.len() != n * p || p == 0 {
        return Err(DataError::invalid(format!("{what}: {n} samples × {p} features: need at least 2 samples and 1 feature")));
    }
    if cfg.batch == 0 || cfg.max_epochs == 0 {
        return Err(DataError::invalid(format!("{what}: batch and max_epochs must be at least 1")));
    }
    if let Some(i) = x.iter().position(|v| !v.is_finite()) {
        return Err(DataError::invalid(format!("{what}: feature {} of sample {} is not finite", i % p, i / p)));
    }
    let k = targets.outputs();
    let mut mean64 = vec![0f64; p];
    for row in x.chunks_exact(p) {
        for (m, &v) in mean64.iter_mut().zip(row) {
            *m += v as f64;
        }
    }
    mean64.iter_mut().for_each(|m| *m /= n as f64);
    let mut var64 = vec![0f64; p];
    for row in x.chunks_exact(p) {
        for ((s, &v), &m) in var64.iter_mut().zip(row).zip(&mean64) {
            *s += (v as f64 - m).powi(2);
        }
    }
    let mean: Vec<f32> = mean64.iter().map(|&m| m as f32).collect();
    let scale: Vec<f32> = var64.iter().map(|&s| if s / n as f64 > 1e-24 { (s / n as f64).sqrt() as f32 } else { 1.0 }).collect();
    for row in x.chunks_exact_mut(p) {
        for ((v, &m), &s) in row.iter_mut().zip(&mean).zip(&scale) {
            *v = (*v - m) / s;
        }
    }
    // Hold out a random validation set; train on the rest.
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(&mut rng);
    let n_val = cfg.validation.min(n / 10);
    let (val_idx, train_idx) = order.split_at(n_val);
    let mut train_idx = train_idx.to_vec();
    let gather = |idx: &[usize], buf: &mut Vec<f32>| {
        buf.clear();
        for &r in idx {
            buf.extend_from_slice(&x[r * p..(r + 1) * p]);
        }
    };
    let mut val_x = Vec::new();
    gather(val_idx, &mut val_x);

    let mut w = Mat::<f32>::zeros(p, k);
    let mut bias = vec![0f32; k];
    let (mut m_w, mut v_w) = (Mat::<f32>::zeros(p, k), Mat::<f32>::zeros(p, k));
    let (mut m_b, mut v_b) = (vec![0f32; k], vec![0f32; k]);
    let mut grad_w = Mat::<f32>::zeros(p, k);
    let (beta1, beta2, eps) = (0.9f32, 0.999f32, 1e-8f32);
    let mut lr = cfg.learning_rate;
    let mut step = 0i32;
    let (mut batch_x, mut out) = (Vec::new(), Vec::new());
    let mut best = (f64::INFINITY, w.clone(), bias.clone(), 0usize);
    let (mut since_best, mut since_lr) = (0usize, 0usize);
    let mut epochs_run = 0;
    for epoch in 1..=cfg.max_epochs {
        epochs_run = epoch;
        train_idx.shuffle(&mut rng);
        let mut train_loss = 0.0;
        for idx in train_idx.chunks(cfg.batch) {
            let b = idx.len();
            gather(idx, &mut batch_x);
            let xb = MatRef::from_row_major_slice(batch_x.as_slice(), b, p);
            logits_of(xb, &w, &bias, &mut out);
            train_loss += targets.loss_and_gradient(&mut out, idx);
            // Gradient of the batch's mean loss.
            let g = MatRef::from_row_major_slice(out.as_slice(), b, k);
            faer::linalg::matmul::matmul(grad_w.as_mut(), Accum::Replace, xb.transpose(), g, 1.0 / b as f32, Par::Seq);
            let grad_b: Vec<f32> = (0..k).map(|c| (0..b).map(|r| g[(r, c)]).sum::<f32>() / b as f32).collect();
            step += 1;
            let (c1, c2) = (1.0 - beta1.powi(step), 1.0 - beta2.powi(step));
            let adam = |param: &mut f32, m: &mut f32, v: &mut f32, g: f32| {
                *m = beta1 * *m + (1.0 - beta1) * g;
                *v = beta2 * *v + (1.0 - beta2) * g * g;
                *param -= lr * (*m / c1) / ((*v / c2).sqrt() + eps);
            };
            for c in 0..k {
                fn col(m: &mut Mat<f32>, c: usize) -> &mut [f32] {
                    m.col_mut(c).try_as_col_major_mut().expect("faer matrices are column-major").as_slice_mut()
                }
                let (wc, mc, vc) = (col(&mut w, c), col(&mut m_w, c), col(&mut v_w, c));
                let gc = grad_w.col(c).try_as_col_major().expect("column-major").as_slice();
                for j in 0..p {
                    adam(&mut wc[j], &mut mc[j], &mut vc[j], gc[j]);
                }
                adam(&mut bias[c], &mut m_b[c], &mut v_b[c], grad_b[c]);
            }
        }
        // Validation loss (the training loss when the set is too small to hold any out).
        let val_loss = if n_val > 0 {
            let mut loss = 0.0;
            for (ci, chunk) in val_x.chunks(2048 * p).enumerate() {
                let rows = chunk.len() / p;
                logits_of(MatRef::from_row_major_slice(chunk, rows, p), &w, &bias, &mut out);
                loss += targets.loss_and_gradient(&mut out, &val_idx[ci * 2048..ci * 2048 + rows]);
            }
            loss / n_val as f64
        } else {
            train_loss / train_idx.len() as f64
        };
        if val_loss < best.0 {
            best = (val_loss, w.clone(), bias.clone(), epoch);
            since_best = 0;
            since_lr = 0;
        } else {
            since_best += 1;
            since_lr += 1;
            if since_best >= cfg.patience {
                break;
            }
            if since_lr >= cfg.lr_patience {
                lr *= 0.5;
                since_lr = 0;
            }
        }
    }
    let (_, weights, bias, best_epoch) = best;
    Ok(AdamLinear { weights, bias, mean, scale, epochs_run, best_epoch })
}

impl SoftmaxClassifier {
    /// `x`: `n` rows of `p` features (row-major, standardised here in place); `labels` in
    /// `0..n_classes`.
    pub fn fit(x: Vec<f32>, n: usize, p: usize, labels: &[usize], n_classes: usize, cfg: &AdamHeadConfig) -> Result<SoftmaxClassifier> {
        if labels.len() != n {
            return Err(DataError::invalid(format!("softmax head: {n} samples but {} labels", labels.len())));
        }
        if let Some(i) = labels.iter().position(|&l| l >= n_classes) {
            return Err(DataError::invalid(format!("softmax head: label {} of sample {i} is not below {n_classes}", labels[i])));
        }
        Ok(SoftmaxClassifier { linear: fit_adam("softmax head", x, n, p, Targets::Classes(labels, n_classes), cfg)?, n_classes })
    }

    /// Logits of one feature vector.
    pub fn decision(&self, f: &[f32]) -> Vec<f64> {
        self.linear.outputs(f)
    }

    /// Its numbers and arithmetic.
    pub fn parts(&self) -> crate::features::LinearParts {
        self.linear.parts(0.0, 1.0)
    }

    /// Writes the head under `{prefix}.*`.
    pub fn save(&self, st: &mut State, prefix: &str) {
        self.linear.save(st, prefix);
    }

    /// Reads a head of `n_classes` classes over `features` features.
    pub fn load(st: &State, prefix: &str, features: usize, n_classes: usize) -> Result<SoftmaxClassifier> {
        Ok(SoftmaxClassifier { linear: AdamLinear::load(st, prefix, features, n_classes.max(2))?, n_classes })
    }

    /// Epochs run and the one whose weights were kept (1-based).
    pub fn epochs(&self) -> (usize, usize) {
        (self.linear.epochs_run, self.linear.best_epoch)
    }

    /// Learned weights and biases.
    pub fn n_params(&self) -> usize {
        self.linear.n_params()
    }
}

impl AdamRegressor {
    /// `x`: `n` rows of `p` features (row-major, standardised here in place); `y` the targets.
    pub fn fit(x: Vec<f32>, n: usize, p: usize, y: &[f64], cfg: &AdamHeadConfig) -> Result<AdamRegressor> {
        if y.len() != n {
            return Err(DataError::invalid(format!("least-squares head: {n} samples but {} targets", y.len())));
        }
        if let Some(i) = y.iter().position(|v| !v.is_finite()) {
            return Err(DataError::invalid(format!("least-squares head: target of sample {i} is not finite")));
        }
        let y_mean = y.iter().sum::<f64>() / n.max(1) as f64;
        let sd = (y.iter().map(|v| (v - y_mean).powi(2)).sum::<f64>() / n.max(1) as f64).sqrt();
        let y_scale = if sd > 1e-12 { sd } else { 1.0 };
        let z: Vec<f32> = y.iter().map(|v| ((v - y_mean) / y_scale) as f32).collect();
        Ok(AdamRegressor { linear: fit_adam("least-squares head", x, n, p, Targets::Values(&z), cfg)?, y_mean, y_scale })
    }

    /// Writes the head under `{prefix}.*` (with the target's mean and scale).
    pub fn save(&self, st: &mut State, prefix: &str) {
        self.linear.save(st, prefix);
        st.put_f64(&format!("{prefix}.target_mean_scale"), vec![self.y_mean, self.y_scale]);
    }

    /// Reads a head over `features` features.
    pub fn load(st: &State, prefix: &str, features: usize) -> Result<AdamRegressor> {
        let name = format!("{prefix}.target_mean_scale");
        let ms = st.f64_len(&name, 2, "the target's mean and scale")?;
        expect_finite(&name, ms)?;
        Ok(AdamRegressor { linear: AdamLinear::load(st, prefix, features, 1)?, y_mean: ms[0], y_scale: ms[1] })
    }

    /// The predicted value of one feature vector, in the target's units.
    pub fn predict(&self, f: &[f32]) -> f64 {
        self.y_mean + self.y_scale * self.linear.outputs(f)[0]
    }

    /// Its numbers and arithmetic.
    pub fn parts(&self) -> crate::features::LinearParts {
        self.linear.parts(self.y_mean, self.y_scale)
    }

    /// Learned weights and biases.
    pub fn n_params(&self) -> usize {
        self.linear.n_params()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn the_gradient_is_softmax_minus_one_hot_and_the_loss_is_the_cross_entropy() {
        let mut logits = vec![1.0f32, 2.0, 0.5, -1.0, 0.0, 3.0];
        let loss = softmax_cross_entropy(&mut logits, 3, [1usize, 2].into_iter());
        let p = |v: [f64; 3], i: usize| v[i].exp() / v.iter().map(|x| x.exp()).sum::<f64>();
        let expected = -p([1.0, 2.0, 0.5], 1).ln() - p([-1.0, 0.0, 3.0], 2).ln();
        assert!((loss - expected).abs() < 1e-5, "{loss} vs {expected}");
        assert!((logits[1] as f64 - (p([1.0, 2.0, 0.5], 1) - 1.0)).abs() < 1e-6);
        assert!((logits[3] as f64 - p([-1.0, 0.0, 3.0], 0)).abs() < 1e-6);
        // Each row of the gradient sums to zero.
        assert!(logits.chunks(3).all(|r| r.iter().sum::<f32>().abs() < 1e-6));
    }

    #[test]
    fn the_least_squares_head_recovers_a_linear_target_as_the_ridge_does() {
        let (n, p) = (2000, 8);
        let mut r = ChaCha8Rng::seed_from_u64(9);
        let x: Vec<f32> = (0..n * p).map(|_| r.random_range(-1.0f32..1.0)).collect();
        let y: Vec<f64> = (0..n).map(|i| 300.0 + 40.0 * x[i * p] as f64 - 25.0 * x[i * p + 5] as f64 + r.random_range(-1.0..1.0)).collect();
        let cfg = AdamHeadConfig { batch: 32, ..AdamHeadConfig::default() };
        let m = AdamRegressor::fit(x.clone(), n, p, &y, &cfg).unwrap();
        let ridge = crate::ridge::RidgeRegressor::fit(&x, n, p, &y, &crate::ridge::default_alphas()).unwrap();
        let rmse = |f: &dyn Fn(&[f32]) -> f64| ((0..n).map(|i| (f(&x[i * p..(i + 1) * p]) - y[i]).powi(2)).sum::<f64>() / n as f64).sqrt();
        let (adam, exact) = (rmse(&|f| m.predict(f)), rmse(&|f| ridge.predict(f)));
        // The noise is U(−1, 1): RMSE 0.58 at best; the target's SD is about 27.
        assert!(adam < exact * 1.1 + 0.05, "Adam RMSE {adam}, ridge {exact}");
        assert!(AdamRegressor::fit(x.clone(), n, p, &y[..10], &cfg).unwrap_err().to_string().contains("10 targets"));
        let mut bad = y.clone();
        bad[3] = f64::NAN;
        assert!(AdamRegressor::fit(x, n, p, &bad, &cfg).unwrap_err().to_string().contains("sample 3"));
    }

    #[test]
    fn learns_separable_classes_deterministically_and_refuses_bad_input() {
        let (n, p) = (600, 20);
        let mut r = ChaCha8Rng::seed_from_u64(4);
        let labels: Vec<usize> = (0..n).map(|i| i % 3).collect();
        let x: Vec<f32> = (0..n * p).map(|i| r.random_range(-1.0f32..1.0) + if i % p < 3 && labels[i / p] == i % p { 1.5 } else { 0.0 }).collect();
        // Small batches: the recipe is made for sets of 10,000 and more (many steps per epoch).
        let cfg = AdamHeadConfig { validation: 60, batch: 16, ..AdamHeadConfig::default() };
        let m = SoftmaxClassifier::fit(x.clone(), n, p, &labels, 3, &cfg).unwrap();
        let argmax = |d: Vec<f64>| (0..3).max_by(|&a, &b| d[a].total_cmp(&d[b])).unwrap();
        let correct = (0..n).filter(|&i| argmax(m.decision(&x[i * p..(i + 1) * p])) == labels[i]).count();
        assert!(correct >= 540, "{correct}/{n} (epochs {:?})", m.epochs());
        let (run, kept) = m.epochs();
        assert!(kept >= 1 && kept <= run);
        // As accurate as the cross-validated ridge on the same features, within 2 %.
        let ridge = crate::ridge::RidgeClassifier::fit(&x, n, p, &labels, 3, &crate::ridge::default_alphas()).unwrap();
        let ridge_correct = (0..n).filter(|&i| ridge.predict(&x[i * p..(i + 1) * p]) == labels[i]).count();
        assert!(correct + 12 >= ridge_correct, "softmax {correct}, ridge {ridge_correct} (epochs {:?})", m.epochs());
        let again = SoftmaxClassifier::fit(x.clone(), n, p, &labels, 3, &cfg).unwrap();
        assert_eq!(m.decision(&x[..p]), again.decision(&x[..p]), "same seed, same model");
        let mut bad = x.clone();
        bad[p + 4] = f32::INFINITY;
        let e = SoftmaxClassifier::fit(bad, n, p, &labels, 3, &cfg).unwrap_err().to_string();
        assert!(e.contains("feature 4 of sample 1"), "{e}");
        let mut bad_labels = labels.clone();
        bad_labels[7] = 3;
        assert!(SoftmaxClassifier::fit(x, n, p, &bad_labels, 3, &cfg).unwrap_err().to_string().contains("sample 7"));
    }
}
