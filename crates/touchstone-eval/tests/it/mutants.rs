//! The mutation test for `predict` (issue 18): deterministic mutants of a real trained model
//! folder (`model.json`, `model.bpk`) and of a real sample CSV. Each prediction must succeed with
//! finite outputs or fail with a one-line error naming the model folder or the sample file —
//! never panic, never hang. The mutator is the loaders' (touchstone-data/tests/mutate). The
//! mutants are the same every run, but the files they mutate are not quite: `model.bpk` holds
//! burn's random parameter ids and `model.json` the training time, so how many mutants predict
//! varies by a few between runs; every mutant's outcome is checked all the same.

#[path = "../../../touchstone-data/tests/it/mutate/mod.rs"]
mod mutate;

use mutate::{guarded, Mutator};
use std::path::{Path, PathBuf};
use std::time::Duration;
use touchstone_eval::predict::{run, PredictOptions};
use touchstone_eval::protocol::{train, TrainOptions};

/// The first BasicMotions test case as the CSV `predict` reads (rows = time steps).
fn sample_csv(d: &Path) -> Vec<u8> {
    let ds = touchstone_data::load(&format!("ts:{}/BasicMotions", d.display())).unwrap();
    let s = &ds.samples[ds.len() - 1].signal;
    let mut csv = ds.channel_names.join(",") + "\n";
    for row in s.data.chunks(s.channels) {
        csv += &row.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(",");
        csv.push('\n');
    }
    csv.into_bytes()
}

/// Predicts under the guard; checks what came back.
fn check(what: &str, model: PathBuf, input: PathBuf, names: &[&Path]) -> bool {
    let o = PredictOptions {
        model,
        input: input.display().to_string(),
        stream: false,
        stride: None,
        out: None,
        crop_longer: false,
        no_unknown: false,
        novelty_window: None,
    };
    let result = guarded(what, Duration::from_secs(60), move || {
        let mut out = Vec::new();
        run(&o, std::io::empty(), &mut out).map(|_| out).map_err(|e| format!("{e:#}"))
    });
    match result {
        Ok(out) => {
            let text = String::from_utf8(out).unwrap();
            assert!(!text.is_empty(), "{what}: succeeded with no output");
            for line in text.lines() {
                let v: serde_json::Value = serde_json::from_str(line).unwrap_or_else(|e| panic!("{what}: output `{line}` is not JSON: {e}"));
                let probs = v["probabilities"].as_array().unwrap_or_else(|| panic!("{what}: no probabilities in {line}"));
                assert!(probs.iter().all(|p| p.as_f64().is_some_and(f64::is_finite)), "{what}: non-finite output {line}");
            }
            true
        }
        Err(msg) => {
            assert!(names.iter().any(|n| msg.contains(&n.display().to_string())), "{what}: the error names neither {names:?}: {msg}");
            assert!(!msg.contains('\n'), "{what}: the error is not one line: {msg}");
            false
        }
    }
}

#[test]
fn mutants_of_a_model_folder_and_a_sample_predict_or_fail_naming_the_file() {
    let Some(d) = touchstone_data::shared::data_dir() else { return };
    let base = tempfile::tempdir().unwrap();
    let trained = base.path().join("trained");
    let data = format!("ts:{}/BasicMotions?modalities=acc:0-2,gyro:3-5", d.display());
    let mut o = TrainOptions::new(&data, "haptr2-light", &trained);
    o.epochs = Some(2);
    o.latency_calls = 10;
    train(&o, 0.25).unwrap();
    let manifest = std::fs::read(trained.join("model.json")).unwrap();
    let weights = std::fs::read(trained.join("model.bpk")).unwrap();
    let sample = sample_csv(&d);
    // With the checksum of the mutated weights (a stamp that matches, as a re-stamp of a damaged
    // file would write), they reach burn's reader instead of stopping at the checksum test.
    let stamped = |weights: &[u8]| {
        let mut m: serde_json::Value = serde_json::from_slice(&manifest).unwrap();
        m["weights_sha256"] = serde_json::Value::String(touchstone_models::artifact::sha256_hex(weights));
        serde_json::to_vec_pretty(&m).unwrap()
    };

    // (which file, how many mutants, whether the manifest keeps its checksum)
    let plan = [("model.json", 90, true), ("model.bpk", 20, true), ("model.bpk", 60, false), ("sample.csv", 80, true)];
    let mut m = Mutator::new(0x5eed);
    let (mut served, mut refused) = (0, 0);
    for (pi, &(target, count, checked)) in plan.iter().enumerate() {
        for k in 0..count {
            let dir = base.path().join(format!("p{pi}-m{k}"));
            let model = dir.join("model");
            std::fs::create_dir_all(&model).unwrap();
            let mut files = [manifest.clone(), weights.clone(), sample.clone()];
            let i = ["model.json", "model.bpk", "sample.csv"].iter().position(|f| *f == target).unwrap();
            let (how, bytes) = m.mutate(&files[i]);
            files[i] = bytes;
            if !checked {
                files[0] = stamped(&files[1]);
            }
            std::fs::write(model.join("model.json"), &files[0]).unwrap();
            std::fs::write(model.join("model.bpk"), &files[1]).unwrap();
            let input = dir.join("sample.csv");
            std::fs::write(&input, &files[2]).unwrap();
            let what = format!("{target} mutant {k}{} ({how})", if checked { "" } else { " with weights_sha256 re-stamped" });
            if check(&what, model.clone(), input.clone(), &[&model, &input]) {
                served += 1;
            } else {
                refused += 1;
            }
            std::fs::remove_dir_all(&dir).unwrap();
        }
    }
    println!("predict: {} mutants, {served} predicted, {refused} refused with an error naming the file", served + refused);
    assert!(served > 0 && refused > 0 && served + refused >= 250);
}
