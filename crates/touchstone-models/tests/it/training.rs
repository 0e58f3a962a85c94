//! Training on real data (BasicMotions): determinism, resumption, model files, bad model files.

use crate::setup::setup;
use std::path::Path;
use touchstone_data::{shared, Dataset, Partition};
use touchstone_models::batch::Prepared;
use touchstone_models::train::{train, RunOptions};
use touchstone_models::{fit, FitOptions};
use touchstone_models::{ModelName, TrainConfig, TrainedModel};

fn basic_motions() -> Option<Dataset> {
    let d = shared::data_dir()?;
    Some(touchstone_data::load(&format!("ts:{}/BasicMotions?modalities=acc:0-2,gyro:3-5", d.display())).unwrap())
}

fn one_thread() {
    let _ = rayon::ThreadPoolBuilder::new().num_threads(1).build_global();
}

fn test_logits(m: &touchstone_models::Classifier, te: &Prepared) -> Vec<f32> {
    let xs: Vec<&[f32]> = te.x.iter().map(|v| v.as_slice()).collect();
    let ps: Vec<&[bool]> = te.pad.iter().map(|v| v.as_slice()).collect();
    let dev = touchstone_models::device::inference_device();
    touchstone_models::infer::forward_probs(m, &xs, &ps, te.seq_len, te.channels, &dev).0.concat()
}

#[test]
fn same_seed_same_model_other_seed_other_model() {
    one_thread();
    let Some(ds) = basic_motions() else { return };
    let s = setup(&ds, "haptr2-light");
    let tc = TrainConfig { epochs: 3, batch_size: 8, ..Default::default() };
    let run = RunOptions::default();
    let a = train(&s.cfg, &tc, &s.tr, &s.va, &run).unwrap();
    let b = train(&s.cfg, &tc, &s.tr, &s.va, &run).unwrap();
    let c = train(&s.cfg, &TrainConfig { seed: 7, ..tc.clone() }, &s.tr, &s.va, &run).unwrap();
    assert_eq!(
        a.history,
        b.history.iter().map(|r| touchstone_models::train::EpochRecord { seconds: a.history[r.epoch - 1].seconds, ..r.clone() }).collect::<Vec<_>>()
    );
    assert_eq!(test_logits(&a.model, &s.te), test_logits(&b.model, &s.te), "same seed, bit-identical model");
    assert_ne!(test_logits(&a.model, &s.te), test_logits(&c.model, &s.te));
}

#[test]
fn resumed_training_equals_uninterrupted_training() {
    one_thread();
    let Some(ds) = basic_motions() else { return };
    let s = setup(&ds, "haptr-light");
    let tc = TrainConfig { epochs: 4, batch_size: 8, ..Default::default() };
    let full = train(&s.cfg, &tc, &s.tr, &s.va, &RunOptions::default()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let ck = RunOptions { checkpoint_dir: Some(dir.path()), ..Default::default() };
    let first = train(&s.cfg, &tc, &s.tr, &s.va, &RunOptions { stop_after_epochs: Some(2), ..ck.clone() }).unwrap();
    assert_eq!(first.history.len(), 2, "interrupted after two epochs");
    let resumed = train(&s.cfg, &tc, &s.tr, &s.va, &ck).unwrap();
    assert_eq!(resumed.resumed_from_epoch, Some(2));
    assert_eq!(resumed.history.len(), 4);
    let loss = |h: &[touchstone_models::train::EpochRecord]| h.iter().map(|r| (r.train_loss, r.val_loss)).collect::<Vec<_>>();
    assert_eq!(loss(&resumed.history), loss(&full.history), "same losses epoch by epoch");
    assert_eq!(test_logits(&resumed.model, &s.te), test_logits(&full.model, &s.te));
}

/// Accuracy of `m` on a prepared set.
fn accuracy(m: &touchstone_models::Classifier, set: &Prepared) -> f64 {
    let probs = test_logits(m, set);
    let k = probs.len() / set.len();
    let hits =
        probs.chunks(k).zip(&set.labels).filter(|(p, &y)| p.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).map(|(i, _)| i) == Some(y)).count();
    hits as f64 / set.len() as f64
}

#[test]
fn keep_epoch_returns_the_best_or_the_last_epochs_weights() {
    // The returned model scores on the validation part exactly what the history recorded for
    // the epoch it claims to be from.
    one_thread();
    let Some(ds) = basic_motions() else { return };
    let mut s = setup(&ds, "haptr-light");
    // Validation labels rotated by one class: the better the model learns, the worse its
    // validation loss, so the best epoch comes early and the last is another.
    s.va.labels.iter_mut().for_each(|y| *y = (*y + 1) % 4);
    let tc = TrainConfig { epochs: 8, batch_size: 8, patience: 8, lr: 3e-3, ..Default::default() };
    let best = train(&s.cfg, &tc, &s.tr, &s.va, &RunOptions::default()).unwrap();
    let last =
        train(&s.cfg, &TrainConfig { keep_epoch: touchstone_models::train::KeepEpoch::Last, ..tc.clone() }, &s.tr, &s.va, &RunOptions::default())
            .unwrap();
    assert_eq!(last.best_epoch, 8, "the last epoch is the one kept");
    assert!(best.best_epoch < 8, "a run whose best epoch is not its last (else the test shows nothing)");
    assert_eq!(
        best.history,
        last.history
            .iter()
            .map(|r| touchstone_models::train::EpochRecord { seconds: best.history[r.epoch - 1].seconds, ..r.clone() })
            .collect::<Vec<_>>(),
        "the same run"
    );
    for (out, what) in [(&best, "best"), (&last, "last")] {
        let rec = &out.history[out.best_epoch - 1];
        assert!(
            (accuracy(&out.model, &s.va) - rec.val_accuracy).abs() < 1e-9,
            "{what}: epoch {} recorded val accuracy {}",
            out.best_epoch,
            rec.val_accuracy
        );
    }
}

fn fit_small(ds: &Dataset, dir: &Path) -> TrainedModel {
    let opts = FitOptions {
        model: ModelName::parse("haptr2-light").unwrap(),
        train: TrainConfig { epochs: 2, batch_size: 8, ..Default::default() },
        data_spec: "ts:BasicMotions".into(),
        show_progress: false,
        latency_calls: 20,
        dropout: None,
        max_memory_gib: touchstone_models::fit::DEFAULT_MAX_MEMORY_GIB,
        exemplars: touchstone_models::adapt::DEFAULT_PER_CLASS,
        false_alarm_rate: touchstone_models::artifact::Novelty::DEFAULT_FALSE_ALARM_RATE,
        features: None,
    };
    let train = ds.subset(&ds.partition_indices(Partition::Train));
    let m = fit(&train, &opts, None).unwrap();
    m.save(dir).unwrap();
    m
}

#[test]
fn model_directory_round_trip_and_corruption() {
    one_thread();
    let Some(ds) = basic_motions() else { return };
    let dir = tempfile::tempdir().unwrap();
    let m = fit_small(&ds, dir.path());
    // MAL: squeeze 2 x (3 + 1 + 2), query 6, key and value 2 x (100 x 2 + 2), output 6 = 428;
    // body: projection 8 -> 16 (144), 2 LayerNorms (64), 2 encoder layers (10 784),
    // BatchNorm(100) (200), head 100 -> 4 (404) = 11 596.
    assert_eq!(m.params(), 428 + 11_596, "HAPTR2-Light at T = 100, 4 classes");
    let loaded = TrainedModel::load(dir.path()).unwrap();
    let test = ds.subset(&ds.partition_indices(Partition::Test));
    let sig: Vec<_> = test.samples.iter().map(|s| s.signal.clone()).collect();
    let (p1, p2) = (m.predict(&sig).unwrap(), loaded.predict(&sig).unwrap());
    for (a, b) in p1.iter().zip(&p2) {
        assert_eq!(a.probabilities, b.probabilities, "identical after save + load");
        let w = a.modality_weights.as_ref().unwrap();
        assert_eq!((w.len(), w[0].len()), (100, 2), "per-step weights over 2 modalities");
    }
    // Nothing half-written is left behind by the atomic writes.
    let leftovers: Vec<_> =
        std::fs::read_dir(dir.path()).unwrap().filter_map(|e| e.ok()).filter(|e| e.file_name().to_string_lossy().ends_with(".tmp")).collect();
    assert!(leftovers.is_empty());

    // Channels in another order are refused with what differs.
    let mut swapped = test.clone();
    swapped.channel_names.swap(0, 1);
    let e = loaded.check_compatible(&swapped).unwrap_err().to_string();
    assert!(e.contains("another order") && e.contains("dim_0"), "{e}");
    let e = loaded.predict(&[touchstone_data::Signal::new(vec![0.0; 10], 5)]).unwrap_err().to_string();
    assert!(e.contains("5 channels") && e.contains("expects 6"), "{e}");
    let mut nan = sig[0].clone();
    nan.data[13] = f32::NAN;
    assert!(loaded.predict(&[nan]).unwrap_err().to_string().contains("non-finite value at time step 2"));

    // A truncated weights file and a corrupt manifest are clear errors.
    let w = dir.path().join("model.bpk");
    let bytes = std::fs::read(&w).unwrap();
    std::fs::write(&w, &bytes[..bytes.len() / 2]).unwrap();
    let e = TrainedModel::load(dir.path()).err().expect("truncated weights rejected").to_string();
    assert!(e.contains("model.bpk"), "{e}");
    std::fs::write(&w, &bytes).unwrap();
    let mp = dir.path().join("model.json");
    let text = std::fs::read_to_string(&mp).unwrap();
    std::fs::write(&mp, &text[..text.len() / 3]).unwrap();
    let e = TrainedModel::load(dir.path()).err().expect("corrupt manifest rejected").to_string();
    assert!(e.contains("model.json") && e.contains("corrupt manifest"), "{e}");
    let e = TrainedModel::load(&dir.path().join("nope")).err().unwrap().to_string();
    assert!(e.contains("not a model directory"), "{e}");
}

#[test]
fn a_front_end_in_model_json_is_checked_at_load() {
    // A hand-edited or hostile `features` block is refused naming the field, never run (a hop of
    // 0 would divide by zero; a wrong window would feed the network another shape).
    one_thread();
    let Some(ds) = basic_motions() else { return };
    let dir = tempfile::tempdir().unwrap();
    let opts = FitOptions {
        model: ModelName::parse("cnn-spectrogram").unwrap(),
        train: TrainConfig { epochs: 1, batch_size: 8, ..Default::default() },
        data_spec: "ts:BasicMotions".into(),
        show_progress: false,
        latency_calls: 5,
        dropout: None,
        max_memory_gib: touchstone_models::fit::DEFAULT_MAX_MEMORY_GIB,
        exemplars: touchstone_models::adapt::DEFAULT_PER_CLASS,
        false_alarm_rate: touchstone_models::artifact::Novelty::DEFAULT_FALSE_ALARM_RATE,
        features: None,
    };
    let train = ds.subset(&ds.partition_indices(Partition::Train));
    let m = fit(&train, &opts, None).unwrap();
    m.save(dir.path()).unwrap();
    assert_eq!((m.seq_len(), m.net_input()), (100, (9, 66)), "100 raw steps → 9 frames of 6 channels × 11 bins");
    let mp = dir.path().join("model.json");
    let good: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&mp).unwrap()).unwrap();
    for (edit, want) in [
        (("front_end", "hop", serde_json::json!(0)), "features.front_end: window 20 and hop 0"),
        (("front_end", "window", serde_json::json!(30)), "features: 6 channels through the front-end give 96 features, expected the config's 66"),
        (("front_end", "channels", serde_json::json!(["dim_0", "nope"])), "`nope` is not a channel"),
        (("input_len", "", serde_json::json!(60)), "features.input_len: 60 steps give 5 frames, expected the config's 9"),
    ] {
        let mut v = good.clone();
        let (a, b, value) = edit;
        if b.is_empty() {
            v["features"][a] = value;
        } else {
            v["features"][a][b] = value;
        }
        std::fs::write(&mp, serde_json::to_string(&v).unwrap()).unwrap();
        let e = TrainedModel::load(dir.path()).err().expect("refused").to_string();
        assert!(e.contains("model.json") && e.contains(want), "{a}.{b}: {e}");
    }
}

#[test]
fn returned_model_is_the_best_epoch() {
    one_thread();
    let Some(ds) = basic_motions() else { return };
    let s = setup(&ds, "haptr-light");
    // Warm restarts make the last epochs differ from the best one.
    let tc = TrainConfig { epochs: 12, batch_size: 8, sgdr_period: Some(3), patience: 100, ..Default::default() };
    let out = train(&s.cfg, &tc, &s.tr, &s.va, &RunOptions::default()).unwrap();
    let best = &out.history[out.best_epoch - 1];
    assert!(out.history.iter().all(|r| r.val_loss >= best.val_loss));
    let probs = test_logits(&out.model, &s.va);
    let k = 4;
    let correct = probs.chunks(k).zip(&s.va.labels).filter(|(p, &y)| p.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap().0 == y).count();
    assert_eq!(correct as f64 / s.va.len() as f64, best.val_accuracy, "weights and BatchNorm statistics of epoch {}", out.best_epoch);
    let nll: f64 = probs.chunks(k).zip(&s.va.labels).map(|(p, &y)| -(p[y] as f64).ln()).sum::<f64>() / s.va.len() as f64;
    // Class weights are uniform here (8 per class in va), so the weighted loss is the plain NLL.
    assert!((nll - best.val_loss).abs() < 1e-4, "val loss {nll} vs recorded {}", best.val_loss);
}

/// `model` trained for a few epochs (batch 16) on `train`: enough to move every weight and
/// BatchNorm statistic away from its initial value.
fn fit_briefly(train: &Dataset, model: &str, data: &str, epochs: usize) -> TrainedModel {
    let opts = FitOptions {
        model: ModelName::parse(model).unwrap(),
        train: TrainConfig { epochs, batch_size: 16, ..Default::default() },
        data_spec: data.to_string(),
        show_progress: false,
        latency_calls: 10,
        dropout: None,
        max_memory_gib: touchstone_models::fit::DEFAULT_MAX_MEMORY_GIB,
        exemplars: touchstone_models::adapt::DEFAULT_PER_CLASS,
        false_alarm_rate: touchstone_models::artifact::Novelty::DEFAULT_FALSE_ALARM_RATE,
        features: None,
    };
    fit(train, &opts, None).unwrap()
}

#[test]
fn fast_path_agrees_with_burn_on_trained_models_over_the_test_set() {
    // Every model family trained on BasicMotions (and on JapaneseVowels: variable length,
    // padded), then every test sample through both paths: the same class, probabilities within
    // 1e-4. Trained BatchNorm statistics, gates and fusion heads, not just random weights.
    one_thread();
    let Some(d) = shared::data_dir() else { return };
    use touchstone_models::infer::Path as P;
    let motions = format!("ts:{}/BasicMotions?modalities=acc:0-2,gyro:3-5", d.display());
    let vowels = format!("ts:{}/JapaneseVowels?modalities=a:0-5,b:6-11", d.display());
    let mut runs =
        vec![(motions.clone(), "haptr2-light"), (format!("ts:{}/BasicMotions", d.display()), "haptr-light"), (vowels.clone(), "haptr2-light")];
    for model in ["tcn-light", "cnn-rnn", "cnn", "cnn-lstm", "cnn-bilstm", "fusion-late", "fusion-moe", "fusion-mid", "fusion-lmf"] {
        runs.push((motions.clone(), model));
    }
    runs.extend([(vowels.clone(), "tcn-light"), (vowels.clone(), "cnn-rnn"), (vowels, "fusion-mid")]);
    for (data, model) in runs {
        let ds = touchstone_data::load(&data).unwrap();
        let train_ds = ds.subset(&ds.partition_indices(Partition::Train));
        let test = ds.subset(&ds.partition_indices(Partition::Test));
        let m = fit_briefly(&train_ds, model, &data, 4);
        m.fast().unwrap_or_else(|e| panic!("{model} has no fast path: {e}"));
        let signals: Vec<touchstone_data::Signal> = test.samples.iter().map(|s| s.signal.clone()).collect();
        let fast = m.predict_on(&signals, P::Fast).unwrap();
        let slow = m.predict_on(&signals, P::Burn).unwrap();
        for (i, (a, b)) in fast.iter().zip(&slow).enumerate() {
            assert_eq!(a.class_index, b.class_index, "{data} {model}: sample {i}");
            let dp = a.probabilities.iter().zip(&b.probabilities).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max);
            assert!(dp < 1e-4, "{data} {model}: sample {i}: probabilities differ by {dp}");
            if let (Some(wa), Some(wb)) = (&a.modality_weights, &b.modality_weights) {
                let dw = wa.iter().flatten().zip(wb.iter().flatten()).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max);
                assert!(dw < 1e-4, "{model}: modality weights differ by {dw}");
            }
        }
    }
}

#[test]
fn fast_path_agrees_with_burn_on_trained_regressors() {
    // The stiffness nets as regressors of a real target (UCR/TSER Covid3Month), trained, then
    // every test series through both paths: values within 1e-4 of the target's spread.
    one_thread();
    let Some(d) = shared::data_dir() else { return };
    use touchstone_models::infer::Path as P;
    let data = format!("ts:{}/Covid3Month", d.display());
    let ds = touchstone_data::load(&data).unwrap();
    let train_ds = ds.subset(&ds.partition_indices(Partition::Train));
    let test = ds.subset(&ds.partition_indices(Partition::Test));
    let signals: Vec<touchstone_data::Signal> = test.samples.iter().map(|s| s.signal.clone()).collect();
    for model in ["cnn", "cnn-lstm", "cnn-bilstm"] {
        let m = fit_briefly(&train_ds, model, &data, 3);
        let spread = m.manifest.target_scale.as_ref().map(|s| s.restore(1.0) - s.restore(0.0)).unwrap().abs();
        let fast = m.predict_values_on(&signals, P::Fast).unwrap();
        let slow = m.predict_values_on(&signals, P::Burn).unwrap();
        assert_eq!(fast.len(), test.len());
        let d = fast.iter().zip(&slow).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(d <= 1e-4 * spread, "{model}: values differ by {d} (target spread {spread})");
    }
}
