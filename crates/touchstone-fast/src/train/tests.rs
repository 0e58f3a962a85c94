//! The fast engine's gradients against burn's autodiff on random networks and batches, padded
//! and unpadded; mutations of the backward pass must fail the same comparison; the dropout
//! backward against a finite difference of the engine's own loss.

use super::*;
use burn::module::{Module, ModuleVisitor, Param};
use burn::nn::loss::CrossEntropyLossConfig;
use burn::optim::GradientsParams;
use burn::tensor::{Bool, Device, Int, Tensor, TensorData};
use touchstone_nn::registry::ModelName;

struct GradsOf<'a> {
    grads: &'a GradientsParams,
    out: Vec<Option<Vec<f32>>>,
}

impl ModuleVisitor for GradsOf<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        self.out.push(self.grads.get::<D>(param.id).map(|g| g.into_data().iter::<f32>().collect()));
    }
}

struct Case {
    x: Vec<f32>,
    valid: Vec<usize>,
    labels: Vec<usize>,
    weights: Vec<f32>,
}

fn case(b: usize, t: usize, c: usize, k: usize, padded: bool, seed: usize) -> Case {
    let x: Vec<f32> = (0..b * t * c).map(|i| (((i + seed * 131) * 7919) % 1013) as f32 / 300.0 - 1.7).collect();
    let valid: Vec<usize> = (0..b).map(|s| if padded && s % 2 == 1 { t - 5 - s } else { t }).collect();
    let mut x = x;
    for (s, &v) in valid.iter().enumerate() {
        // fix_length pads with zeros.
        x[(s * t + v) * c..(s + 1) * t * c].iter_mut().for_each(|e| *e = 0.0);
    }
    Case { x, valid, labels: (0..b).map(|s| (s * 7 + seed) % k).collect(), weights: (0..k).map(|i| 0.5 + i as f32 * 0.3).collect() }
}

/// burn's gradients (one per visited tensor; None for running statistics) and the network's
/// tensors after its training-mode forward (running statistics updated).
fn burn_grads(net: &Classifier, cs: &Case, t: usize, c: usize) -> (Vec<Option<Vec<f32>>>, FlatParams) {
    let device = touchstone_nn::device::training_device();
    let b = cs.labels.len();
    let x = Tensor::<3>::from_data(TensorData::new(cs.x.clone(), [b, t, c]), &device);
    let padded = cs.valid.iter().any(|&v| v < t);
    let pad = padded.then(|| {
        let m: Vec<bool> = cs.valid.iter().flat_map(|&v| (0..t).map(move |s| s >= v)).collect();
        Tensor::<2, Bool>::from_data(TensorData::new(m, [b, t]), &device)
    });
    let y = Tensor::<1, Int>::from_data(TensorData::new(cs.labels.iter().map(|&l| l as i64).collect::<Vec<_>>(), [b]), &device);
    let (logits, _) = net.forward(x, pad);
    let loss = CrossEntropyLossConfig::new().with_weights(Some(cs.weights.clone())).init(&device).forward(logits, y);
    let grads = GradientsParams::from_grads(loss.backward(), net);
    let mut v = GradsOf { grads: &grads, out: Vec::new() };
    net.visit(&mut v);
    // burn keeps a running statistic's update per thread until it is read in sync.
    let norms: Vec<&burn::nn::BatchNorm> = match net {
        Classifier::Haptr(h) => vec![&h.time_norm],
        Classifier::Haptr2(h) => std::iter::once(&h.body.time_norm).chain(h.attention.squeeze.iter().map(|s| &s.norm)).collect(),
        _ => vec![],
    };
    for bn in norms {
        bn.running_mean.value_sync();
        bn.running_var.value_sync();
    }
    (v.out, FlatParams::of(net))
}

/// Norm scales and shifts away from burn's 1 and 0 (at those, HAPTR's per-step feature mean is
/// 0 up to rounding and the classifier sees only rounding noise), running statistics random.
fn randomised(net: Classifier, seed: u32) -> Classifier {
    let mut flat = FlatParams::of(&net);
    for slot in flat.slots.clone() {
        let noise = |i: usize| (mix(seed ^ mix(i as u32)) as f32 / u32::MAX as f32) - 0.5;
        for i in slot.offset..slot.offset + slot.len {
            let v = &mut flat.values[i];
            if slot.path.ends_with("gamma") || slot.path.ends_with("running_var") {
                *v = 1.0 + 0.8 * noise(i);
            } else if slot.path.ends_with("beta") || slot.path.ends_with("running_mean") {
                *v = 0.6 * noise(i);
            }
        }
    }
    flat.write_into(net)
}

/// The largest |a − b| in units of the tolerance 1e-4 |b| + 1e-6 (≤ 1: within tolerance).
fn excess(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(x, y)| ((x - y).abs() as f64) / (1e-4 * (*y as f64).abs() + 1e-6)).fold(0.0, f64::max)
}

/// The worst error (in tolerances, see [`excess`]) of the fast gradients (and running statistics) against
/// burn's, with the path of that tensor.
fn worst_error(name: &str, padded: bool, seed: usize, kernels: TrainKernels) -> (f64, String) {
    let _turn = touchstone_nn::training_turn();
    let (t, c, k, b) = (37, 6, 4, 5);
    let device = touchstone_nn::device::training_device();
    device.seed(seed as u64 + 3);
    let cfg = match ModelName::parse(name).unwrap().config(t, c, k, vec![vec![0, 1, 2], vec![3, 4, 5]]) {
        touchstone_nn::registry::ModelConfig::Haptr(h) => h.with_dropout(0.0),
        _ => unreachable!(),
    };
    let net = randomised(cfg.init(&device), seed as u32);
    let cs = case(b, t, c, k, padded, seed);
    let mut fast = FastTrainer::new(&net, 0.0).unwrap();
    fast.kernels = kernels;
    let (want, after) = burn_grads(&net, &cs, t, c);
    fast.forward_backward(&StepBatch { x: &cs.x, valid: &cs.valid, labels: &cs.labels, distill: None }, Some(&cs.weights), 9).unwrap();
    let mut worst = (0.0, String::new());
    for (slot, w) in fast.params.slots.iter().zip(&want) {
        let r = slot.offset..slot.offset + slot.len;
        let err = match w {
            Some(w) => excess(&fast.grads[r], w),
            None if !slot.trainable => {
                if std::env::var("DEBUG_BN").is_ok() {
                    eprintln!("{} fast {:?} burn {:?}", slot.path, &fast.params.values[r.start..r.start + 4], &after.values[r.start..r.start + 4]);
                }
                excess(&fast.params.values[r.clone()], &after.values[r])
            }
            None => panic!("{name}: burn has no gradient for {}", slot.path),
        };
        if err > worst.0 {
            worst = (err, slot.path.clone());
        }
    }
    worst
}

#[test]
fn gradients_equal_burns_autodiff_for_haptr_and_haptr2() {
    // Every kernel set this CPU runs: their tiles and lane widths differ (AVX2: 8 lanes).
    let mut sets = vec![portable::SET];
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            sets.push(avx2::SET);
        }
        if std::arch::is_x86_feature_detected!("avx512f") && std::arch::is_x86_feature_detected!("fma") {
            sets.push(avx512::SET);
        }
    }
    for kernels in sets {
        for name in ["haptr-light", "haptr2-light", "haptr2-base"] {
            for padded in [false, true] {
                let (err, path) = worst_error(name, padded, 1, kernels);
                eprintln!("{kernels:?} {name} padded {padded}: worst {err:e} at {path}");
                assert!(
                    err <= 1.0,
                    "{kernels:?} kernels, {name} (padded {padded}): {path} differs from burn's gradient by {err:.2} times the tolerance 1e-4 |g| + 1e-6"
                );
            }
        }
    }
}

#[test]
fn a_dropped_term_in_the_backward_pass_fails_the_comparison() {
    for term in [Term::LayerNormMean, Term::LayerNormProjection, Term::SoftmaxJacobian, Term::BatchNormMean, Term::GeluDensity, Term::ModalitySoftmax]
    {
        mutation::set(Some(term));
        let (err, path) = worst_error("haptr2-light", true, 2, TrainKernels::for_this_cpu());
        eprintln!("without {term:?}: worst {err:e} at {path}");
        mutation::set(None);
        assert!(err > 10.0, "dropping {term:?} went unnoticed (worst error {err:.2} times the tolerance)");
    }
}

#[test]
fn dropout_backward_matches_a_finite_difference_of_the_loss() {
    directional_derivative_check(false);
}

#[test]
fn distillation_backward_matches_a_finite_difference_of_the_loss() {
    directional_derivative_check(true);
}

/// The backward pass's derivative of the loss along a random direction against a central
/// difference, with dropout on and, if `distill`, a distillation term on the first two classes.
fn directional_derivative_check(distill: bool) {
    let _turn = touchstone_nn::training_turn();
    let (t, c, k, b) = (40, 6, 3, 4);
    let device = Device::flex();
    device.seed(5);
    let cfg = match ModelName::parse("haptr2-light").unwrap().config(t, c, k, vec![vec![0, 1, 2], vec![3, 4, 5]]) {
        touchstone_nn::registry::ModelConfig::Haptr(h) => h.with_dropout(0.3),
        _ => unreachable!(),
    };
    let net = randomised(cfg.init(&device), 4);
    let cs = case(b, t, c, k, true, 4);
    // A teacher's targets at τ = 2 on classes 0 and 1 (rows summing to 1, one with a zero, and
    // one sample without a target: a NaN row adds no term, or the loss would be NaN).
    let targets: Vec<f32> = (0..b).flat_map(|s| [[0.7, 0.3], [0.2, 0.8], [1.0, 0.0], [f32::NAN, f32::NAN]][s % 4]).collect();
    let soft = distill.then_some(super::Distill { targets: &targets, temperature: 2.0, strength: 0.8 });
    let batch = StepBatch { x: &cs.x, valid: &cs.valid, labels: &cs.labels, distill: soft };
    let mut fast = FastTrainer::new(&net, 0.3).unwrap();
    let loss = fast.forward_backward(&batch, None, 77).unwrap().loss;
    let grads = fast.grads.clone();
    if distill {
        // The term is there: the loss without it is another number.
        let plain = FastTrainer::new(&net, 0.3).unwrap().forward_backward(&StepBatch { distill: None, ..batch }, None, 77).unwrap().loss;
        assert!((plain - loss).abs() > 1e-3, "distillation added nothing to the loss ({plain} without, {loss} with)");
    }
    // The portable kernels (16 lanes) draw the same masks as this CPU's (AVX2: 8 lanes), so
    // they compute the same loss and gradients up to rounding.
    let mut portable_engine = FastTrainer::new(&net, 0.3).unwrap();
    portable_engine.kernels = portable::SET;
    let portable_loss = portable_engine.forward_backward(&batch, None, 77).unwrap().loss;
    assert!((portable_loss - loss).abs() < 1e-5 * loss.abs(), "loss {loss} here, {portable_loss} with the portable kernels");
    // (A mask drawn differently would change a gradient by its whole size, not by rounding.)
    let e = excess(&portable_engine.grads, &grads);
    assert!(e < 5.0, "the portable kernels' gradients differ by {e:.1} times 1e-4 |g| + 1e-6");
    // A random direction over the trainable tensors; the masks are the same at every call.
    let mut dir = vec![0f32; grads.len()];
    for slot in fast.params.slots.iter().filter(|s| s.trainable) {
        for i in slot.offset..slot.offset + slot.len {
            dir[i] = (mix(i as u32) as f32 / u32::MAX as f32) - 0.5;
        }
    }
    let want: f64 = grads.iter().zip(&dir).map(|(g, u)| (g * u) as f64).sum();
    let base = fast.params.values.clone();
    let eps = 2e-3f32;
    let mut loss_at = |sign: f32| {
        for (i, v) in fast.params.values.iter_mut().enumerate() {
            *v = base[i] + sign * eps * dir[i];
        }
        fast.repack();
        fast.forward_backward(&batch, None, 77).unwrap().loss
    };
    let got = (loss_at(1.0) - loss_at(-1.0)) / (2.0 * eps as f64);
    assert!((got - want).abs() < 0.02 * want.abs().max(1e-3), "directional derivative {got} by differences, {want} by the backward pass");
}

#[test]
fn dropout_masks_keep_one_minus_p_and_depend_on_the_site() {
    let a = Mask::new(0.25, 42, 7, 3);
    let kept = (0..100_000u32).filter(|&i| a.factor(i) > 0.0).count() as f64 / 100_000.0;
    assert!((kept - 0.75).abs() < 0.01, "kept {kept}");
    assert!((0..64u32).all(|i| a.factor(i) == 0.0 || (a.factor(i) - 1.0 / 0.75).abs() < 1e-6));
    let pairs = (0..50_000u32).map(|k| a.pair(2 * k)).flat_map(|(x, y)| [x, y]).filter(|&f| f > 0.0).count() as f64 / 100_000.0;
    assert!((pairs - 0.75).abs() < 0.01, "pairs kept {pairs}");
    let b = Mask::new(0.25, 42, 8, 3);
    let same = (0..10_000u32).filter(|&i| (a.factor(i) > 0.0) == (b.factor(i) > 0.0)).count();
    assert!(same < 7_000, "two sites drew nearly the same mask ({same} of 10000 agree)");
}

#[test]
fn the_attention_lanes_draw_the_pair_masks_and_their_bits_give_back_the_factors() {
    fn check<const FMA: bool, const W: usize>(m: &Mask) {
        for block in 0..500u32 {
            let u = block * W as u32;
            let (factor, bits) = m.lanes::<FMA, W>(u);
            let want: Vec<f32> = (0..W as u32 / 2).flat_map(|k| <[f32; 2]>::from(m.pair(u + 2 * k))).collect();
            assert_eq!(factor.to_vec(), want, "lanes from element {u}");
            assert_eq!((0..W).filter(|&l| (bits >> l) & 1 == 1).count(), want.iter().filter(|&&f| f > 0.0).count());
            assert_eq!(m.factors_of_bits::<FMA, W>(bits), factor, "factors of the bits {bits:#b}");
        }
    }
    let m = Mask::new(0.3, 9, 4, 2);
    check::<false, 16>(&m);
    // W = 8 takes the AVX2 intrinsics (the AVX2 kernels' width), FMA with W = 16 the AVX-512 ones.
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        check::<true, 8>(&m);
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") {
        check::<true, 16>(&m);
    }
}

#[test]
fn training_attention_forward_equals_softmax_attention_on_both_sides_of_the_score_bound() {
    // Scale 0.5 keeps every score bound small (one pass, no shift), 170 puts bounds between 64
    // and 95 (one pass, shifted) and 600 past 95 (the
    // two-pass fallback). The log-sum-exp the backward pass reads must be right on both.
    let (t, d, heads, valid) = (37usize, 16, 4, 30);
    let tp = t.div_ceil(LANES) * LANES;
    let dk = d / heads;
    let no_dropout = Mask::new(0.0, 1, 1, 1);
    for scale_q in [0.5f32, 170.0, 600.0] {
        let qkv: Vec<f32> =
            (0..3 * d * tp).map(|i| ((mix(i as u32) as f32 / u32::MAX as f32) - 0.5) * if i < d * tp { scale_q } else { 1.0 }).collect();
        let (mut ctx, mut lse, mut drop, mut work) = (vec![0f32; d * tp], vec![0f32; heads * tp], Vec::new(), Work::default());
        let scale = 1.0 / (dk as f32).sqrt();
        attention_forward::<false, 16>(&qkv, &mut ctx, &mut lse, &mut drop, &mut work, AttnShape { t, tp, d, heads, valid, scale }, &no_dropout);
        // The widest score bound (base 2) of head 0, to see that each case takes its branch.
        let norm = |r: usize, j: usize| (0..dk).map(|f| qkv[(r + f) * tp + j].powi(2)).sum::<f32>().sqrt();
        let k_max = (0..valid).map(|j| norm(d, j)).fold(0f32, f32::max);
        let widest = (0..t).map(|i| norm(0, i)).fold(0f32, f32::max) * scale * std::f32::consts::LOG2_E * k_max;
        let branch_ok = match scale_q {
            0.5 => widest <= 64.0,
            170.0 => widest > 64.0 && widest <= 95.0,
            _ => widest > 95.0,
        };
        assert!(branch_ok, "scale {scale_q}: widest bound {widest} is not in the branch this case is for");
        for h in 0..heads {
            for i in 0..valid {
                let s: Vec<f64> = (0..valid)
                    .map(|j| (0..dk).map(|f| qkv[(h * dk + f) * tp + i] as f64 * qkv[(d + h * dk + f) * tp + j] as f64).sum::<f64>() * scale as f64)
                    .collect();
                let m = s.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                let z: f64 = s.iter().map(|v| (v - m).exp()).sum();
                let want_lse = (m + z.ln()) / std::f64::consts::LN_2;
                let got_lse = lse[h * tp + i] as f64;
                assert!((got_lse - want_lse).abs() < 1e-4 * want_lse.abs().max(1.0), "scale {scale_q}: lse {got_lse} vs {want_lse}");
                for f in 0..dk {
                    let want: f64 = s.iter().enumerate().map(|(j, v)| (v - m).exp() / z * qkv[(2 * d + h * dk + f) * tp + j] as f64).sum();
                    let got = ctx[(h * dk + f) * tp + i] as f64;
                    assert!((got - want).abs() < 1e-5 + 1e-4 * want.abs(), "scale {scale_q}, head {h}, query {i}: {got} vs {want}");
                }
            }
        }
    }
}
