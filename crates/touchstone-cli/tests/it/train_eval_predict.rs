//! `inspect`, `train`, `eval`, `cv`, `predict` (batch and streaming) end to end: contract fields, accuracy floors on real data, one-line errors for bad input.

use crate::common::*;
use std::io::Write;
use std::process::Stdio;

#[test]
fn bad_input_gives_one_line_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = d.join("m").display().to_string();
    assert!(fails(&["inspect", "csv:whatever"]).contains("unknown format `csv`"));
    assert!(fails(&["inspect", "ts:/no/such/dir"]).contains("/no/such/dir"));
    let nan = write(d, "nan.ts", "@classLabel true a b\n@data\n1,2:a\n1,NaN:b\n");
    assert!(fails(&["inspect", &format!("ts:{nan}")]).contains("nan.ts:4"));
    let one = write(d, "one.ts", "@classLabel true a b\n@data\n1,2:a\n1,3:a\n2,2:a\n");
    assert!(fails(&["train", "--data", &format!("ts:{one}"), "--model", "haptr-light", "--out", &out]).contains("only 1 class"));
    let few = write(d, "few.ts", "@classLabel true a b\n@data\n1,2:a\n1,3:b\n2,2:a\n");
    assert!(
        fails(&["cv", "--data", &format!("ts:{few}"), "--model", "haptr-light", "--folds", "5", "--out", &out]).contains("fewer than the 5 folds")
    );
    assert!(fails(&["train", "--data", &format!("ts:{few}"), "--model", "transformer-xl", "--out", &out]).contains("unknown model"));

    // A real (tiny) model, then data that does not fit it.
    let good = write(d, "good.ts", &tiny_ts(2, 40));
    ok(&["train", "--data", &format!("ts:{good}"), "--model", "haptr-light", "--out", &out, "--epochs", "2", "--latency-calls", "10"]);
    let three = write(d, "three.ts", &tiny_ts(3, 10));
    let e = fails(&["eval", "--model", &out, "--data", &format!("ts:{three}"), "--split", "all"]);
    assert!(e.contains("expects 2 channels") && e.contains("has 3"), "{e}");
    let unknown = write(d, "unknown.ts", &tiny_ts(2, 10).replace("@classLabel true a b", "@classLabel true a b c").replacen(":b\n", ":c\n", 1));
    let e = fails(&["eval", "--model", &out, "--data", &format!("ts:{unknown}"), "--split", "all"]);
    assert!(e.contains("class `c`") && e.contains("not one the model knows"), "{e}");
    let csv = write(d, "s.csv", "dim_0,dim_1\n1,2\n3,x\n");
    assert!(fails(&["predict", "--model", &out, "--input", &csv]).contains("s.csv:3: column 2: `x` is not a number"));
    let csv = write(d, "r.csv", "1,2\n3\n");
    assert!(fails(&["predict", "--model", &out, "--input", &csv]).contains("r.csv:2: row has 1 values"));
    let csv = write(d, "h.csv", "dim_0,dim_9\n1,2\n");
    assert!(fails(&["predict", "--model", &out, "--input", &csv]).contains("header lacks channel `dim_1`"));
    let weights = Path::new(&out).join("model.bpk");
    std::fs::write(&weights, b"not a burnpack").unwrap();
    assert!(fails(&["eval", "--model", &out, "--data", &format!("ts:{good}"), "--split", "all"]).contains("model.bpk"));
    assert!(fails(&["bench", "--model", "haptr2-light", "--shape", "160by6"]).contains("--shape"));
    let e = fails(&["train", "--data", &format!("ts:{good}"), "--model", "haptr-light", "--out", &out, "--augment", "shift=0.1,warp=2"]);
    assert!(e.contains("unknown key `warp`"), "{e}");
    assert!(
        fails(&["train", "--data", &format!("ts:{good}"), "--model", "haptr-light", "--out", &out, "--augment", "noise=-1"]).contains("non-negative")
    );
}

#[test]
fn basic_motions_train_eval_predict_stream() {
    let Some(s) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bm");
    let data = format!("ts:{}/BasicMotions", s.display());
    ok(&["train", "--data", &data, "--model", "haptr-light", "--out", out.to_str().unwrap()]);
    let r = json(&out.join("report.json"));
    let acc = r["accuracy"].as_f64().unwrap();
    assert!(acc >= 0.90, "HAPTR-Light on BasicMotions test: {acc} (floor 0.90)");
    for k in ["acc_min", "acc_min_class", "per_class", "confusion", "params", "latency_us"] {
        assert!(!r[k].is_null(), "report.json lacks `{k}`");
    }
    assert_eq!(r["per_class"].as_array().unwrap().len(), 4);
    assert!(
        r["latency_us"]["median"].as_f64().unwrap() > 0.0 && r["latency_us"]["p99"].as_f64().unwrap() >= r["latency_us"]["median"].as_f64().unwrap()
    );
    assert!(r["training"]["samples_per_s"].as_f64().unwrap() > 0.0);
    assert!(out.join("report.md").exists() && out.join("confusion.png").exists() && out.join("model.bpk").exists());

    let ev = dir.path().join("ev");
    ok(&["eval", "--model", out.to_str().unwrap(), "--data", &data, "--split", "test", "--out", ev.to_str().unwrap()]);
    assert_eq!(json(&ev.join("report.json"))["accuracy"], r["accuracy"], "eval reproduces train's test figure");

    // One test sample as CSV (header = channel names, in shuffled column order).
    let ds = touchstone_data::load(&data).unwrap();
    let test: Vec<_> = ds.samples.iter().filter(|x| x.partition == Some(touchstone_data::Partition::Test)).collect();
    let sample = &test[0].signal;
    let mut csv = String::from("dim_5,dim_0,dim_1,dim_2,dim_3,dim_4\n");
    for t in 0..sample.len() {
        let row = sample.row(t);
        csv += &format!("{},{},{},{},{},{}\n", row[5], row[0], row[1], row[2], row[3], row[4]);
    }
    let csv_p = write(dir.path(), "sample.csv", &csv);
    let line = ok(&["predict", "--model", out.to_str().unwrap(), "--input", &csv_p]);
    let p: Value = serde_json::from_str(line.lines().next().unwrap()).unwrap();
    let probs: Vec<f64> = p["probabilities"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert!((probs.iter().sum::<f64>() - 1.0).abs() < 1e-4);
    let truth = &ds.class_names[test[0].target.class().unwrap()];
    assert_eq!(p["class"].as_str().unwrap(), truth, "a correctly classified test sample");

    // Streaming: 120 rows, window 100, stride 10 → windows ending at rows 100, 110, 120.
    let mut child = bin()
        .args(["predict", "--model", out.to_str().unwrap(), "--input", "-", "--stream", "--stride", "10"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    {
        let mut stdin = child.stdin.take().unwrap();
        for t in 0..120 {
            let row = sample.row(t % sample.len());
            writeln!(stdin, "{}", row.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(",")).unwrap();
        }
    }
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success());
    let lines: Vec<Value> = String::from_utf8(o.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.iter().map(|l| l["step"].as_u64().unwrap()).collect::<Vec<_>>(), vec![100, 110, 120]);
    assert_eq!(lines[0]["class"].as_str().unwrap(), truth, "the first window is the sample itself");
    assert!(lines[0]["latency_us"].as_f64().unwrap() > 0.0);
}

#[test]
fn icub_cross_validation_floor() {
    let Some(s) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("icub");
    let data = format!("icub:{}/icub_grasp", s.display());
    ok(&["cv", "--data", &data, "--model", "haptr-light", "--folds", "5", "--out", out.to_str().unwrap(), "--latency-calls", "200"]);
    let r = json(&out.join("report.json"));
    assert_eq!(r["folds"].as_array().unwrap().len(), 5);
    let mean = r["mean_accuracy"].as_f64().unwrap();
    assert!(mean >= 0.95, "HAPTR-Light iCub 5-fold CV: {mean} (floor 0.95)");
    assert!(r["sd_accuracy"].as_f64().unwrap() >= 0.0 && r["mean_acc_min"].as_f64().unwrap() <= mean);
    assert!(out.join("fold-3/report.json").exists() && out.join("confusion.png").exists());
}

#[test]
fn inspect_summarises_a_dataset() {
    let Some(s) = shared() else { return };
    let t = ok(&["inspect", &format!("ts:{}/BasicMotions?modalities=acc:0-2,gyro:3-5", s.display())]);
    assert!(t.contains("samples     80") && t.contains("modality    acc") && t.contains("Badminton") && t.contains("equal length"), "{t}");
    let t = ok(&["inspect", &format!("vulpi:{}/vulpi_terrain", s.display())]);
    assert!(t.contains("samples     5478") && t.contains("modality    wheel"), "{t}");
}

#[test]
fn regression_targets_train_evaluate_cross_validate_and_predict() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let data = format!("ts:{}", write(d, "level.ts", &level_ts(120)));
    let model = d.join("cnn").display().to_string();
    ok(&["train", "--data", &data, "--model", "cnn", "--out", &model, "--epochs", "30", "--latency-calls", "5"]);
    let r = json(&Path::new(&model).join("report.json"));
    let (mae, mape, rmse) = (r["mae"].as_f64().unwrap(), r["mape"].as_f64().unwrap(), r["rmse"].as_f64().unwrap());
    assert!(rmse >= mae && mape > 0.0, "mae {mae} mape {mape} rmse {rmse}");
    // Predicting the mean level (SD ≈ 2.9 over 0..9.9) would give MAE ≈ 2.5: the model learned.
    assert!(mae < 1.0, "MAE {mae}");
    assert!(Path::new(&model).join("predicted.png").exists());
    let lines = ok(&["predict", "--model", &model, "--input", &data]);
    assert_eq!(lines.lines().count(), 120);
    assert!(lines.lines().next().unwrap().contains("\"value\""), "{lines}");
    // A classifier's data is refused by a regressor, with a one-line error.
    let cls = format!("ts:{}", write(d, "tiny.ts", &tiny_ts(1, 20)));
    assert!(fails(&["eval", "--model", &model, "--data", &cls]).contains("predicts a real value"));
    assert!(fails(&["train", "--data", &data, "--model", "cnn", "--loss", "l7", "--out", &model]).contains("expected mse, huber"));
    let cv = d.join("cv").display().to_string();
    ok(&["cv", "--data", &data, "--model", "cnn", "--folds", "3", "--epochs", "2", "--out", &cv, "--latency-calls", "5"]);
    let r = json(&Path::new(&cv).join("report.json"));
    assert_eq!(r["folds"].as_array().unwrap().len(), 3);
    for k in ["mae", "mape", "rmse", "mean_mae", "sd_mae", "mean_mape"] {
        assert!(r[k].is_number(), "cv report lacks {k}");
    }
    assert!(r["folds"][0]["mae"].is_number());
}

#[test]
fn streaming_ten_thousand_steps_matches_offline_prediction_of_the_same_windows() {
    let Some(s) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m");
    let o = out.display().to_string();
    let data = format!("ts:{}/BasicMotions?modalities=acc:0-2,gyro:3-5", s.display());
    ok(&["train", "--data", &data, "--model", "haptr2-light", "--epochs", "5", "--seed", "3", "--out", &o, "--latency-calls", "10"]);
    let ds = touchstone_data::load(&data).unwrap();
    let test: Vec<&touchstone_data::Sample> = ds.samples.iter().filter(|x| x.partition == Some(touchstone_data::Partition::Test)).collect();
    stream_equals_offline(&o, &test, 100, 25, 100, dir.path());
}

#[test]
fn a_spectrogram_front_end_streams_raw_rows_as_offline() {
    // The front-end lives in model.json: `predict --stream` buffers raw rows (85 at 50 Hz, the
    // 1.7 s window) and runs the same spectrogram and standardiser as offline prediction.
    let Some(s) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let data = format!("vulpi:{}/vulpi_terrain?stride=1.7", s.display());
    let ds = touchstone_data::load(&data).unwrap();
    let samples: Vec<&touchstone_data::Sample> = ds.samples.iter().step_by(7).take(60).collect();
    for (model, features, frames, epochs) in
        [("cnn-spectrogram", None, 7, "3"), ("haptr2-light", Some("spectrogram:window=16,hop=6,log=true,group=band"), 12, "12")]
    {
        let o = dir.path().join(model).display().to_string();
        let mut args = vec!["train", "--data", &data, "--model", model, "--epochs", epochs, "--seed", "4", "--out", &o, "--latency-calls", "5"];
        if let Some(f) = features {
            args.extend(["--features", f]);
        }
        ok(&args);
        let m = json(&Path::new(&o).join("model.json"));
        assert_eq!(m["features"]["input_len"], 85, "{model}: the raw window is recorded");
        assert_eq!(m["config"]["seq_len"], frames, "{model}: the network reads frames");
        assert_eq!(m["channel_names"].as_array().unwrap().len(), 10, "{model}: callers send the raw channels");
        let classes = stream_equals_offline(&o, &samples, 85, 17, if model == "haptr2-light" { frames } else { 0 }, dir.path());
        assert!(classes.len() > 1, "{model}: every window got one class; the comparison shows nothing");
        // The benchmark times the network on its own input shape (frames × features).
        let bench = ok(&["bench", "--model", &o, "--calls", "20"]);
        let channels = m["config"]["n_channels"].as_u64().unwrap();
        assert!(bench.contains(&format!("({frames}x{channels},")), "{bench}");
    }
    // Too short a window for one frame is refused before training.
    let e = fails(&[
        "train",
        "--data",
        &data,
        "--model",
        "haptr-light",
        "--features",
        "spectrogram:window=100",
        "--out",
        &dir.path().join("x").display().to_string(),
    ]);
    assert!(e.contains("85 time steps") && e.contains("100 steps"), "{e}");
}

/// Streams the rows of `samples` one after another (10,000 rows, cycling; windows straddle
/// samples) into `predict --stream` of model `o` with window `t`, and checks every window's
/// prediction equals offline `predict` of the same rows (`weights_per_window` modality-weight
/// rows in each, 0 for a model without them). Returns the classes the windows got.
fn stream_equals_offline(
    o: &str,
    samples: &[&touchstone_data::Sample],
    t: usize,
    stride: usize,
    weights_per_window: usize,
    dir: &Path,
) -> std::collections::BTreeSet<String> {
    let rows: Vec<Vec<f32>> =
        samples.iter().flat_map(|x| (0..x.signal.len()).map(|t| x.signal.row(t).to_vec()).collect::<Vec<_>>()).cycle().take(10_000).collect();
    let text = |r: &Vec<f32>| r.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(",");
    let mut child = bin()
        .args(["predict", "--model", o, "--input", "-", "--stream", "--stride", &stride.to_string()])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    // Feed stdin from another thread: the output (~80 KB) would fill the pipe meanwhile.
    let mut stdin = child.stdin.take().unwrap();
    let feed: String = rows.iter().map(|r| text(r) + "\n").collect();
    let writer = std::thread::spawn(move || stdin.write_all(feed.as_bytes()).unwrap());
    let so = child.wait_with_output().unwrap();
    writer.join().unwrap();
    assert!(so.status.success(), "{o}");
    let streamed: Vec<Value> = String::from_utf8(so.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    // Windows end at steps t, t + stride, ..., up to 10000.
    let ends: Vec<usize> = (t..=rows.len()).step_by(stride).collect();
    assert_eq!(streamed.iter().map(|l| l["step"].as_u64().unwrap() as usize).collect::<Vec<_>>(), ends);
    // The same windows offline, as one CSV of samples separated by blank lines.
    let mut csv = String::new();
    for &e in &ends {
        for r in &rows[e - t..e] {
            csv += &text(r);
            csv.push('\n');
        }
        csv.push('\n');
    }
    let csv_p = write(dir, "windows.csv", &csv);
    let offline: Vec<Value> = ok(&["predict", "--model", o, "--input", &csv_p]).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(offline.len(), ends.len());
    let mut classes = std::collections::BTreeSet::new();
    for (a, b) in streamed.iter().zip(&offline) {
        assert_eq!(a["class"], b["class"], "window ending at {}", a["step"]);
        classes.insert(a["class"].to_string());
        let pa: Vec<f64> = a["probabilities"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let pb: Vec<f64> = b["probabilities"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        assert!(pa.iter().zip(&pb).all(|(x, y)| (x - y).abs() < 1e-6), "{pa:?} vs {pb:?}");
        let w = a["modality_weights"].as_array().map_or(0, |w| w.len());
        assert_eq!(w, weights_per_window, "modality-weight rows per window");
        assert!(a["latency_us"].as_f64().unwrap() > 0.0);
    }
    classes
}

/// `model.json` without what a run measures (its timings) and the weights' digest.
fn manifest_without_timings(dir: &Path) -> serde_json::Value {
    let mut m = json(&dir.join("model.json"));
    for k in ["train_samples_per_s", "train_s", "weights_sha256"] {
        m.as_object_mut().unwrap().remove(k);
    }
    for e in m["history"].as_array_mut().unwrap() {
        e.as_object_mut().unwrap().remove("seconds");
    }
    m
}

#[test]
fn the_same_data_and_seed_give_byte_identical_weights_in_two_processes() {
    // burn draws parameter ids at random and burnpack stores them: `save` renumbers them, so a
    // model is reproducible down to its bytes (and the Python package's parity holds).
    let dir = tempfile::tempdir().unwrap();
    let data = format!("ts:{}?modalities=a:0-1,b:2-2", write(dir.path(), "tiny.ts", &tiny_ts(3, 24)));
    for model in ["haptr2-light", "tcn-light"] {
        let outs: Vec<_> = (0..2).map(|i| dir.path().join(format!("{model}-{i}"))).collect();
        for o in &outs {
            ok(&[
                "train",
                "--data",
                &data,
                "--model",
                model,
                "--epochs",
                "2",
                "--seed",
                "5",
                "--out",
                &o.display().to_string(),
                "--latency-calls",
                "3",
            ]);
        }
        let bpk = |o: &Path| std::fs::read(o.join("model.bpk")).unwrap();
        assert!(bpk(&outs[0]) == bpk(&outs[1]), "{model}: model.bpk differs between two runs of the same seed");
        assert_eq!(manifest_without_timings(&outs[0]), manifest_without_timings(&outs[1]), "{model}");
    }
}
