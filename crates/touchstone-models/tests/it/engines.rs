//! The fast training engine against burn's on real data: the same accuracy within noise over
//! several seeds (BasicMotions: fixed length; JapaneseVowels: variable length, so padded), loss
//! curves that follow each other, and a checkpoint written by one engine resumed by the other.

use crate::setup::setup;
use touchstone_data::shared;
use touchstone_models::batch::Prepared;
use touchstone_models::train::{train, Engine, RunOptions};
use touchstone_models::TrainConfig;

fn accuracy(m: &touchstone_models::Classifier, te: &Prepared) -> f64 {
    let xs: Vec<&[f32]> = te.x.iter().map(|v| v.as_slice()).collect();
    let ps: Vec<&[bool]> = te.pad.iter().map(|v| v.as_slice()).collect();
    let dev = touchstone_models::device::inference_device();
    let probs = touchstone_models::infer::forward_probs(m, &xs, &ps, te.seq_len, te.channels, &dev).0;
    let right = probs.iter().zip(&te.labels).filter(|(p, &y)| p.iter().enumerate().fold(0, |b, (k, &v)| if v > p[b] { k } else { b }) == y).count();
    right as f64 / te.len() as f64
}

#[test]
fn fast_and_burn_engines_learn_the_same_on_basic_motions_and_japanese_vowels() {
    let _ = rayon::ThreadPoolBuilder::new().num_threads(1).build_global();
    let Some(d) = shared::data_dir() else { return };
    for (name, epochs) in [("BasicMotions", 80), ("JapaneseVowels", 50)] {
        let ds = touchstone_data::load(&format!("ts:{}/{name}", d.display())).unwrap();
        let s = setup(&ds, "haptr-light");
        if name == "JapaneseVowels" {
            assert!(s.tr.any_padding, "JapaneseVowels has series of different lengths");
        }
        let (mut acc, mut gap) = ([0.0f64; 2], 0.0f64);
        let seeds = [1u64, 2, 3];
        for seed in seeds {
            let runs: Vec<_> = [Engine::Fast, Engine::Burn]
                .into_iter()
                .map(|engine| {
                    let tc = TrainConfig { epochs, batch_size: 16, patience: epochs, seed, engine, ..Default::default() };
                    let out = train(&s.cfg, &tc, &s.tr, &s.va, &RunOptions::default()).unwrap();
                    assert_eq!(out.engine, engine);
                    out
                })
                .collect();
            for (a, r) in acc.iter_mut().zip(&runs) {
                *a += accuracy(&r.model, &s.te) / seeds.len() as f64;
            }
            // The loss curves: the mean gap over the epochs, relative to burn's mean loss, and
            // both fall to well under their first epoch's loss.
            let (f, b) = (&runs[0].history, &runs[1].history);
            let mean_b = b.iter().map(|r| r.train_loss).sum::<f64>() / b.len() as f64;
            gap = gap.max(f.iter().zip(b).map(|(x, y)| (x.train_loss - y.train_loss).abs()).sum::<f64>() / f.len() as f64 / mean_b);
            for h in [f, b] {
                assert!(h.last().unwrap().train_loss < 0.5 * h[0].train_loss, "{name} seed {seed}: the loss did not fall ({h:?})");
            }
        }
        eprintln!("{name}: test accuracy fast {:.3}, burn {:.3} (mean of {} seeds); loss-curve gap {:.3}", acc[0], acc[1], seeds.len(), gap);
        assert!((acc[0] - acc[1]).abs() <= 0.08, "{name}: fast {:.3} vs burn {:.3}", acc[0], acc[1]);
        assert!(gap < 0.35, "{name}: the loss curves differ by {gap:.3} of burn's mean loss");
    }
}

#[test]
fn a_checkpoint_of_one_engine_resumes_on_the_other() {
    let _ = rayon::ThreadPoolBuilder::new().num_threads(1).build_global();
    let Some(d) = shared::data_dir() else { return };
    let ds = touchstone_data::load(&format!("ts:{}/BasicMotions?modalities=acc:0-2,gyro:3-5", d.display())).unwrap();
    let s = setup(&ds, "haptr2-light");
    for (first, second) in [(Engine::Fast, Engine::Burn), (Engine::Burn, Engine::Fast)] {
        let dir = tempfile::tempdir().unwrap();
        let tc = |engine| TrainConfig { epochs: 4, batch_size: 8, engine, ..Default::default() };
        let run = |stop| RunOptions { checkpoint_dir: Some(dir.path()), stop_after_epochs: stop, ..Default::default() };
        let part = train(&s.cfg, &tc(first), &s.tr, &s.va, &run(Some(2))).unwrap();
        assert_eq!(part.history.len(), 2);
        let rest = train(&s.cfg, &tc(second), &s.tr, &s.va, &run(None)).unwrap();
        assert_eq!(rest.resumed_from_epoch, Some(2), "{first:?} → {second:?}");
        assert_eq!(rest.engine, second);
        assert_eq!(rest.history.len(), 4);
        assert_eq!(rest.history[..2], part.history[..], "{first:?} → {second:?}: the resumed history changed");
        assert!(rest.history.iter().all(|r| r.train_loss.is_finite() && r.val_loss.is_finite()));
    }
}
