//! The kernels against reference functions, and every fast path against burn's forward pass
//! on random networks (BatchNorm statistics randomised, so the folding is exercised), padded and
//! unpadded, streams and images included. Trained models: touchstone-models/tests/it/training.rs.

use super::*;
use burn::module::{Module, RunningState};
use burn::tensor::{Bool, Device, Distribution, TensorData};
use touchstone_nn::fusion::{FusionConfig, FusionMethod, StreamShape};
use touchstone_nn::registry::ModelName;
use touchstone_nn::stiffness::{ConvRegressorConfig, RecurrentBlock};
use touchstone_nn::tcn::CnnRnnConfig;

#[test]
fn exp_and_gelu_match_the_library_functions() {
    for i in -2000..2000 {
        let x = i as f32 * 0.02;
        let (want, got) = (x.exp(), exp::<false>(x));
        assert!(((got - want) / want).abs() < 3e-7, "exp({x}) = {got}, want {want}");
    }
    assert!(exp::<false>(-200.0) >= 0.0 && exp::<false>(-200.0) < 1e-37);
    for i in -600..600 {
        let x = i as f64 * 0.01;
        let want = 0.5 * x * (1.0 + libm_erf(x / std::f64::consts::SQRT_2));
        let got = gelu::<false>(x as f32) as f64;
        assert!((got - want).abs() < 5e-7 * x.abs().max(1.0), "gelu({x}) = {got}, want {want}");
    }
}

#[test]
fn exp2_near_matches_powf_over_its_range() {
    for i in -12600..=12600 {
        let x = i as f32 * 0.01;
        let (want, got) = (2f64.powf(x as f64), exp2_near::<false>(x) as f64);
        assert!(((got - want) / want).abs() < 3e-6, "2^{x} = {got}, want {want}");
    }
}

#[test]
fn every_kernel_set_this_cpu_runs_gives_the_same_gelu_and_softmax_weights() {
    // The kernels compiled for this CPU (AVX-512 here) against the portable ones.
    let xs: Vec<f32> = (0..4099).map(|i| (i as f32 - 2049.0) * 0.013).chain([40.0, -40.0, 0.0]).collect();
    let mut want = xs.clone();
    unsafe { (portable::SET.gelu)(&mut want) };
    let mut got = xs.clone();
    unsafe { (Kernels::for_this_cpu().gelu)(&mut got) };
    for ((x, a), b) in xs.iter().zip(&got).zip(&want) {
        assert!((a - b).abs() <= 2e-6 * x.abs().max(1.0), "gelu({x}): {a} vs {b}");
    }
    let (t, d, heads) = (37usize, 16usize, 4usize);
    let tp = t.div_ceil(LANES) * LANES;
    let qkv: Vec<f32> = (0..3 * d * tp).map(|i| ((i * 7919) % 1013) as f32 / 300.0 - 1.7).collect();
    let (mut c1, mut c2, mut sc) = (vec![0f32; d * tp], vec![0f32; d * tp], vec![0f32; t * (LANES + 2 * d)]);
    unsafe { (portable::SET.attention)(&qkv, &mut c1, &mut sc, AttnShape { t, tp, d, heads, valid: 30, scale: 0.5 }) };
    unsafe { (Kernels::for_this_cpu().attention)(&qkv, &mut c2, &mut sc, AttnShape { t, tp, d, heads, valid: 30, scale: 0.5 }) };
    for (a, b) in c1.iter().zip(&c2) {
        assert!((a - b).abs() < 1e-5, "{a} vs {b}");
    }
}

/// erf by its Taylor series (exact enough for |x| ≤ 4.3 in f64), for the test only.
fn libm_erf(x: f64) -> f64 {
    if x.abs() > 4.0 {
        return x.signum();
    }
    let (mut term, mut sum) = (x, x);
    for n in 1..200 {
        term *= -x * x / n as f64;
        sum += term / (2 * n + 1) as f64;
    }
    2.0 / std::f64::consts::PI.sqrt() * sum
}

/// Fills every BatchNorm of a CNN-RNN or stiffness net with random γ, β and running statistics.
fn randomise_batch_norms(net: &mut Classifier, device: &Device) {
    let rand = |n: usize, lo: f64, hi: f64| Tensor::<1>::random([n], Distribution::Uniform(lo, hi), device);
    let norms: Vec<&mut burn::nn::BatchNorm> = match net {
        Classifier::CnnRnn(m) => m.convs.iter_mut().map(|c| &mut c.norm).collect(),
        Classifier::Conv(m) => m.convs.iter_mut().map(|c| &mut c.norm).collect(),
        Classifier::SpectrogramCnn(m) => vec![&mut m.norm],
        _ => Vec::new(),
    };
    for bn in norms {
        let n = bn.gamma.val().dims()[0];
        bn.gamma = Param::from_tensor(rand(n, 0.5, 1.5));
        bn.beta = Param::from_tensor(rand(n, -0.5, 0.5));
        bn.running_mean = RunningState::new(rand(n, -0.3, 0.3));
        bn.running_var = RunningState::new(rand(n, 0.5, 2.0));
    }
}

/// A pseudo-random sample `[t * c]`, real for `valid` steps and garbage (large values) after.
fn sample(t: usize, c: usize, valid: usize, seed: usize) -> Vec<f32> {
    (0..t * c).map(|i| if i / c < valid { (((i + seed * 977) * 7919) % 1000) as f32 / 400.0 - 1.25 } else { 50.0 + (i % 7) as f32 }).collect()
}

/// burn's logits (and modality weights) of one sample and its streams.
fn burn_forward(net: &Classifier, inputs: &[(Vec<f32>, usize, usize, usize)], device: &Device) -> (Vec<f32>, Option<Vec<f32>>) {
    let tensors: Vec<(Tensor<3>, Option<Tensor<2, Bool>>)> = inputs
        .iter()
        .map(|(x, t, c, valid)| {
            let tx = Tensor::<3>::from_data(TensorData::new(x.clone(), [1, *t, *c]), device);
            let pad =
                (valid < t).then(|| Tensor::<2, Bool>::from_data(TensorData::new((0..*t).map(|s| s >= *valid).collect::<Vec<_>>(), [1, *t]), device));
            (tx, pad)
        })
        .collect();
    let mut it = tensors.into_iter();
    let (x, pad) = it.next().expect("a signal");
    let (logits, w) = net.forward_batch(touchstone_nn::batch::Batch { x, pad, streams: it.collect() });
    (values(logits), w.map(values))
}

/// The fast path of `net` against burn on the given inputs `(x, steps, channels, valid)`.
fn assert_parity(what: &str, net: &Classifier, inputs: &[(Vec<f32>, usize, usize, usize)], device: &Device) {
    let mut fast = FastNet::from_classifier(net).unwrap_or_else(|e| panic!("{what}: {e}"));
    let (want, want_w) = burn_forward(net, inputs, device);
    let ins: Vec<Input> = inputs.iter().map(|(x, t, _, valid)| Input { x, steps: *t, valid: *valid }).collect();
    let mut w = Vec::new();
    let got = fast.forward(ins[0], &ins[1..], Some(&mut w)).to_vec();
    assert_eq!(got.len(), want.len(), "{what}: outputs");
    let diff = got.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
    assert!(diff <= 1e-4, "{what}: max |Δ output| {diff} ({got:?} vs {want:?})");
    match want_w {
        Some(ww) => {
            assert_eq!(w.len(), ww.len(), "{what}: modality weights");
            let dw = w.iter().zip(&ww).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
            assert!(dw <= 1e-5, "{what}: modality weights differ by {dw}");
        }
        None => assert!(w.is_empty(), "{what}: weights from a model without any"),
    }
}

#[test]
fn tcn_cnn_rnn_and_stiffness_nets_match_burn() {
    let _turn = touchstone_nn::training_turn();
    let device = Device::flex();
    device.seed(23);
    let (t, c, k) = (40, 4, 3);
    let mut nets: Vec<(String, Classifier)> = ["tcn-light", "tcn-base", "cnn-rnn", "cnn", "cnn-lstm", "cnn-bilstm"]
        .iter()
        .map(|n| (n.to_string(), ModelName::parse(n).unwrap().config(t, c, k, vec![]).init(&device)))
        .collect();
    nets.push(("cnn-gru".into(), touchstone_nn::registry::ModelConfig::CnnRnn(CnnRnnConfig::new(c, t, k).with_gru(true)).init(&device)));
    nets.push((
        "cnn regressor".into(),
        touchstone_nn::registry::ModelConfig::Conv(ConvRegressorConfig::new(c, t, 1, RecurrentBlock::None)).init(&device),
    ));
    for (name, net) in nets.iter_mut() {
        randomise_batch_norms(net, &device);
        let net = net.clone().valid();
        for (seed, valid) in [(0, t), (1, 27)] {
            assert_parity(&format!("{name}, {valid} real steps"), &net, &[(sample(t, c, valid, seed), t, c, valid)], &device);
        }
    }
}

#[test]
fn spectrogram_cnn_matches_burn() {
    let _turn = touchstone_nn::training_turn();
    let device = Device::flex();
    device.seed(31);
    // The published layout (10 sensors × 11 bins, 7 frames) and an odd one (3 × 5, 9 frames,
    // 5 × 5 kernels of 4 filters).
    for (sensors, bins, frames, cfg) in [
        (10, 11, 7, touchstone_nn::spectro::SpectrogramCnnConfig::new(110, 7, 4, 11)),
        (3, 5, 9, touchstone_nn::spectro::SpectrogramCnnConfig::new(15, 9, 3, 5).with_filters(4).with_kernel(5)),
    ] {
        let mut net = touchstone_nn::registry::ModelConfig::SpectrogramCnn(cfg).init(&device);
        randomise_batch_norms(&mut net, &device);
        let net = net.valid();
        let c = sensors * bins;
        assert_parity(&format!("spectrogram cnn {sensors}x{bins}x{frames}"), &net, &[(sample(frames, c, frames, 3), frames, c, frames)], &device);
    }
}

#[test]
fn fusion_models_match_burn_with_series_static_and_image_streams() {
    let _turn = touchstone_nn::training_turn();
    let device = Device::flex();
    device.seed(29);
    let (t, c) = (30, 5);
    let streams = vec![
        StreamShape { channels: 2, seq_len: 13, image: None },
        StreamShape { channels: 3, seq_len: 1, image: None },
        StreamShape { channels: 2, seq_len: 48, image: Some((8, 6)) },
    ];
    for method in [FusionMethod::Late, FusionMethod::Moe, FusionMethod::Mid, FusionMethod::Lmf] {
        let cfg = FusionConfig::new(c, t, 3, method, vec![vec![0, 1], vec![2], vec![3, 4]]).with_streams(streams.clone());
        let mut net = Classifier::Fusion(cfg.init(&device)).valid();
        if let (Classifier::Fusion(f), FusionMethod::Moe) = (&mut net, method) {
            // The gate's last layer starts at zero (uniform weights): give it weights to test.
            if let touchstone_nn::fusion::FusionHead::Moe(h) = &mut f.head {
                let last = h.gate.last_mut().unwrap();
                last.weight = Param::from_tensor(last.weight.val().random_like(Distribution::Normal(0.0, 0.5)));
            }
        }
        for (seed, valid, stream_valid) in [(0, t, 13), (1, 21, 9)] {
            let inputs = vec![
                (sample(t, c, valid, seed), t, c, valid),
                (sample(13, 2, stream_valid, seed + 5), 13, 2, stream_valid),
                (sample(1, 3, 1, seed + 6), 1, 3, 1),
                (sample(48, 2, 48, seed + 7), 48, 2, 48),
            ];
            assert_parity(&format!("fusion {method:?}, {valid}/{stream_valid} real steps"), &net, &inputs, &device);
        }
    }
    // Static readings as the signal (one step, as BiGS): MLP encoders only.
    let cfg = FusionConfig::new(6, 1, 4, FusionMethod::Mid, vec![vec![0, 1, 2], vec![3, 4, 5]]);
    let net = Classifier::Fusion(cfg.init(&device)).valid();
    assert_parity("fusion Mid on static readings", &net, &[(sample(1, 6, 1, 3), 1, 6, 1)], &device);
}
