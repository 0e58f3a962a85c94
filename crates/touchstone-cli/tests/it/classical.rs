//! Classical methods as model folders (issue 33): `train --model minirocket` (and every other
//! classical method of the registry) writes `model.json` + `model.safetensors`, which `eval`,
//! `predict` (batch and `--stream`) and `bench --model` serve without refitting; the folder is
//! byte-identical for a seed; a damaged folder is refused in one line naming the file and field.

use crate::common::*;
use std::io::Write;
use std::process::Stdio;

const CLASSIFIERS: [&str; 7] = ["rocket", "rocket-per-channel", "minirocket", "minirocket-softmax", "knn-dtw", "1nn-dtw", "knn-dtw-band"];
const REGRESSORS: [&str; 6] = ["rocket", "rocket-per-channel", "minirocket", "knn-dtw", "1nn-dtw", "knn-dtw-band"];

fn train(data: &str, model: &str, out: &Path) -> Value {
    ok(&["train", "--data", data, "--model", model, "--latency-calls", "20", "--out", out.to_str().unwrap()]);
    json(&out.join("report.json"))
}

#[test]
fn every_classical_method_trains_a_folder_that_eval_and_predict_serve_as_fitted() {
    let Some(s) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let data = format!("ts:{}/BasicMotions", s.display());
    let test = format!("ts:{}/BasicMotions/BasicMotions_TEST.ts", s.display());
    for name in CLASSIFIERS {
        let out = dir.path().join(name);
        let r = train(&data, name, &out);
        assert!(out.join("model.safetensors").exists() && !out.join("model.bpk").exists(), "{name}");
        assert_eq!(r["training"]["engine"], "classical", "{name}");
        let acc = r["accuracy"].as_f64().unwrap();
        assert!(acc >= 0.75, "{name} on BasicMotions: accuracy {acc}");
        // The loaded folder scores the test split exactly as the fitted model did.
        let ev = dir.path().join(format!("{name}-eval"));
        ok(&["eval", "--model", out.to_str().unwrap(), "--data", &data, "--out", ev.to_str().unwrap(), "--latency-calls", "10"]);
        let e = json(&ev.join("report.json"));
        assert_eq!((&e["accuracy"], &e["confusion"]), (&r["accuracy"], &r["confusion"]), "{name}: eval of the folder vs train's report");
        // Batch predict: one line per test sample, classes as eval counted them.
        let lines = ok(&["predict", "--model", out.to_str().unwrap(), "--input", &test]);
        let preds: Vec<Value> = lines.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        assert_eq!(preds.len(), 40, "{name}");
        let ds = touchstone_data::load(&test).unwrap();
        let right = preds.iter().zip(&ds.samples).filter(|(p, s)| p["class"] == ds.class_names[s.target.class().unwrap()].as_str()).count();
        assert_eq!(right as f64 / 40.0, acc, "{name}: predict's classes give train's accuracy");
        for p in &preds {
            let probs: Vec<f64> = p["probabilities"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
            assert!((probs.iter().sum::<f64>() - 1.0).abs() < 1e-5, "{name}: {probs:?}");
            let argmax = (0..probs.len()).max_by(|&a, &b| probs[a].total_cmp(&probs[b]).then(b.cmp(&a))).unwrap();
            assert_eq!(p["class_index"].as_u64().unwrap() as usize, argmax, "{name}");
        }
    }
    // Regressors on a real target.
    let covid = format!("ts:{}/Covid3Month", s.display());
    for name in REGRESSORS {
        let out = dir.path().join(format!("{name}-values"));
        let r = train(&covid, name, &out);
        let ev = dir.path().join(format!("{name}-values-eval"));
        ok(&["eval", "--model", out.to_str().unwrap(), "--data", &covid, "--out", ev.to_str().unwrap(), "--latency-calls", "10"]);
        let e = json(&ev.join("report.json"));
        assert_eq!((&e["mae"], &e["rmse"]), (&r["mae"], &r["rmse"]), "{name}: eval of the folder vs train's report");
        assert!(r["rmse"].as_f64().unwrap() < 0.1, "{name} on Covid3Month: RMSE {}", r["rmse"]);
    }
    assert!(fails(&["train", "--data", &covid, "--model", "minirocket-softmax", "--out", dir.path().join("x").to_str().unwrap()])
        .contains("does not learn"));
    // bench --model on a classical folder.
    let bench_json = dir.path().join("bench.json");
    ok(&["bench", "--model", dir.path().join("minirocket").to_str().unwrap(), "--calls", "20", "--json", bench_json.to_str().unwrap()]);
    let b = json(&bench_json);
    assert_eq!((b["path"].as_str(), b["shape"][0].as_u64()), (Some("classical"), Some(100)));
    assert!(b["latency_us"]["median"].as_f64().unwrap() > 0.0 && b["throughput_per_s"].as_f64().unwrap() > 0.0);
}

/// A `.ts` file whose cases are the given windows (`rows` of six channels), labelled `a`.
fn windows_ts(windows: &[&[Vec<f32>]]) -> String {
    let mut s = String::from("@problemName windows\n@dimensions 6\n@equalLength true\n@classLabel true a b\n@data\n");
    for w in windows {
        let dims: Vec<String> = (0..6).map(|c| w.iter().map(|r| r[c].to_string()).collect::<Vec<_>>().join(",")).collect();
        s += &format!("{}:a\n", dims.join(":"));
    }
    s
}

#[test]
fn a_classical_folder_is_byte_identical_for_a_seed_and_streams_as_it_predicts_offline() {
    let Some(s) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let data = format!("ts:{}/BasicMotions", s.display());
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    train(&data, "minirocket-softmax", &a);
    train(&data, "minirocket-softmax", &b);
    for f in ["model.json", "model.safetensors"] {
        assert_eq!(std::fs::read(a.join(f)).unwrap(), std::fs::read(b.join(f)).unwrap(), "{f} differs between two trainings with one seed");
    }
    // 10,000 rows: the test series one after another, over and over.
    let ds = touchstone_data::load(&format!("ts:{}/BasicMotions/BasicMotions_TEST.ts", s.display())).unwrap();
    let rows: Vec<Vec<f32>> = ds.samples.iter().flat_map(|s| (0..s.signal.len()).map(|t| s.signal.row(t).to_vec())).cycle().take(10_000).collect();
    let stride = 50;
    let mut child = bin()
        .args(["predict", "--model", a.to_str().unwrap(), "--input", "-", "--stream", "--stride", &stride.to_string()])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    {
        let mut stdin = std::io::BufWriter::new(child.stdin.take().unwrap());
        for r in &rows {
            writeln!(stdin, "{}", r.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(",")).unwrap();
        }
    }
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let streamed: Vec<Value> = String::from_utf8(o.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(streamed.len(), (10_000 - 100) / stride + 1);
    // The same windows offline, as a data set.
    let windows: Vec<&[Vec<f32>]> = streamed.iter().map(|l| l["step"].as_u64().unwrap() as usize).map(|end| &rows[end - 100..end]).collect();
    let ts = write(dir.path(), "windows.ts", &windows_ts(&windows));
    let offline: Vec<Value> =
        ok(&["predict", "--model", a.to_str().unwrap(), "--input", &format!("ts:{ts}")]).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(offline.len(), streamed.len());
    let mut soft = 0;
    for (i, (s, o)) in streamed.iter().zip(&offline).enumerate() {
        assert_eq!((&s["class"], &s["probabilities"]), (&o["class"], &o["probabilities"]), "window {i} (ending at row {})", s["step"]);
        soft += s["probabilities"].as_array().unwrap().iter().any(|p| p.as_f64().unwrap() > 0.0 && p.as_f64().unwrap() < 1.0) as usize;
    }
    assert!(soft > 0, "the softmax head's probabilities are not all one-hot");
}

#[test]
fn damaged_classical_folders_are_refused_naming_the_file_and_the_field() {
    let Some(s) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let data = format!("ts:{}/BasicMotions", s.display());
    let good = dir.path().join("good");
    train(&data, "rocket", &good);
    let input = format!("ts:{}/BasicMotions/BasicMotions_TEST.ts", s.display());
    let manifest: Value = json(&good.join("model.json"));
    let state = std::fs::read(good.join("model.safetensors")).unwrap();
    // A copy of the folder with `edit` applied to its manifest and `state` as its state file.
    let variant = |name: &str, edit: &dyn Fn(&mut Value), state: &[u8]| -> String {
        let d = dir.path().join(name);
        std::fs::create_dir_all(&d).unwrap();
        let mut m = manifest.clone();
        edit(&mut m);
        std::fs::write(d.join("model.json"), serde_json::to_string_pretty(&m).unwrap()).unwrap();
        std::fs::write(d.join("model.safetensors"), state).unwrap();
        fails(&["predict", "--model", d.to_str().unwrap(), "--input", &input])
    };
    let with_sha = |bytes: &[u8]| -> Box<dyn Fn(&mut Value)> {
        let sha = touchstone_data::io::sha256_hex(bytes);
        Box::new(move |m: &mut Value| m["state_sha256"] = sha.clone().into())
    };
    let e = variant("truncated", &|_| {}, &state[..state.len() / 2]);
    assert!(e.contains("model.safetensors") && e.contains("state_sha256"), "{e}");
    let mut flipped = state.clone();
    let at = flipped.len() - 100;
    flipped[at] ^= 0x10;
    let e = variant("flipped", &|_| {}, &flipped);
    assert!(e.contains("model.safetensors") && e.contains("corrupted"), "{e}");
    // A truncated state whose checksum was re-stamped: the file itself is refused.
    let cut = &state[..state.len() - 4];
    let e = variant("cut-stamped", &*with_sha(cut), cut);
    assert!(e.contains("model.safetensors") && e.contains("not a safetensors file"), "{e}");
    let e = variant("kernels", &|m| m["n_kernels"] = 9_999.into(), &state);
    assert!(e.contains("model.json") && e.contains("n_kernels: 9999") && e.contains("10000 kernels"), "{e}");
    let e = variant(
        "channels",
        &|m| {
            m["channel_names"].as_array_mut().unwrap().pop();
            for f in ["mean", "std"] {
                m["standardizer"][f].as_array_mut().unwrap().pop();
            }
        },
        &state,
    );
    assert!(e.contains("model.json") && e.contains("channel_names: 5") && e.contains("6 channels"), "{e}");
    let e = variant("unknown-field", &|m| m["kernels"] = 3.into(), &state);
    assert!(e.contains("model.json") && e.contains("unknown field `kernels`"), "{e}");
    let e = variant("method", &|m| m["method"]["kernels"] = 500.into(), &state);
    assert!(e.contains("model.json") && e.contains("method: not the hyper-parameters of `rocket`"), "{e}");
    let e = variant("std", &|m| m["standardizer"]["std"][2] = 0.0.into(), &state);
    assert!(e.contains("model.json") && e.contains("standardizer.std[2]"), "{e}");
    let e = variant("missing", &|m| m.as_object_mut().unwrap().remove("seq_len").map(drop).unwrap(), &state);
    assert!(e.contains("model.json") && e.contains("missing field `seq_len`"), "{e}");
    // The classical path refuses the deep-only flags by name, before any fitting.
    let e = fails(&["train", "--data", &data, "--model", "knn-dtw", "--lr", "0.1", "--out", dir.path().join("lr").to_str().unwrap()]);
    assert!(e.contains("--lr") && e.contains("classical method"), "{e}");
}

#[test]
fn classical_cross_validation_keeps_fold_models_and_merges_as_one_run() {
    let Some(s) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let data = format!("ts:{}/BasicMotions", s.display());
    let path = |name: &str| dir.path().join(name).display().to_string();
    let (seq, split) = (path("seq"), path("split"));
    let cv = |out: &str, extra: &[&str]| {
        let mut args = vec!["cv", "--data", &data, "--model", "minirocket", "--folds", "4", "--latency-calls", "10", "--out", out];
        args.extend_from_slice(extra);
        ok(&args)
    };
    cv(&seq, &[]);
    for k in ["1", "2", "3", "4"] {
        cv(&split, &["--fold", k]);
    }
    cv(&split, &["--merge", &split]);
    let reference = json(&Path::new(&seq).join("report.json"));
    assert_eq!(reference["folds"].as_array().unwrap().len(), 4);
    assert!(reference["mean_accuracy"].as_f64().unwrap() >= 0.8, "{}", reference["mean_accuracy"]);
    assert_eq!(without_timings(json(&Path::new(&split).join("report.json"))), without_timings(reference));
    for k in 1..=4 {
        let state = |root: &str| std::fs::read(Path::new(root).join(format!("fold-{k}/model.safetensors"))).unwrap();
        assert!(state(&split) == state(&seq), "fold {k}: another state");
    }
    // A fold's folder is a model folder like any other.
    let fold = Path::new(&seq).join("fold-2");
    assert_eq!(
        ok(&["predict", "--model", fold.to_str().unwrap(), "--input", &format!("ts:{}/BasicMotions/BasicMotions_TEST.ts", s.display())])
            .lines()
            .count(),
        40
    );
}

#[test]
fn a_longer_window_is_refused_or_cut_for_a_classical_model_as_for_a_deep_one() {
    let Some(s) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("m");
    train(&format!("ts:{}/BasicMotions", s.display()), "minirocket-softmax", &model);
    let ds = touchstone_data::load(&format!("ts:{}/BasicMotions/BasicMotions_TEST.ts", s.display())).unwrap();
    let rows: Vec<Vec<f32>> = ds.samples.iter().take(2).flat_map(|s| (0..s.signal.len()).map(|t| s.signal.row(t).to_vec())).collect();
    let csv = |rows: &[Vec<f32>]| -> String {
        let mut text = String::from("dim_0,dim_1,dim_2,dim_3,dim_4,dim_5\n");
        for r in rows {
            text += &format!("{}\n", r.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(","));
        }
        text
    };
    let (long, first) = (write(dir.path(), "long.csv", &csv(&rows[..150])), write(dir.path(), "first.csv", &csv(&rows[..100])));
    let m = model.to_str().unwrap();
    assert!(fails(&["predict", "--model", m, "--input", &long]).contains("sample 0 has 150 time steps, the model reads 100"));
    let cut = ok(&["predict", "--model", m, "--input", &long, "--length-mismatch", "crop"]);
    let direct = ok(&["predict", "--model", m, "--input", &first]);
    let p = |line: &str| -> Value { serde_json::from_str(line.trim()).unwrap() };
    assert_eq!(p(&cut)["probabilities"], p(&direct)["probabilities"], "cropping reads the first 100 rows only");
}
