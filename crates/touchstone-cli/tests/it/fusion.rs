//! Fusion models end to end: unseen BiGS objects, the Vulpi wheel at its own rate, label sets, image modalities.

use crate::common::*;

#[test]
fn fusion_beats_one_nn_on_unseen_bigs_objects_and_reports_moe_gates() {
    let Some(spec) = bigs_spec() else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("moe");
    let o = out.display().to_string();
    ok(&["train", "--data", &spec, "--model", "fusion-moe", "--seed", "1", "--out", &o, "--latency-calls", "50"]);
    let r = json(&out.join("report.json"));
    assert_eq!(r["split"], "test", "train files -> unseen-object test files");
    assert_eq!(r["metrics"]["n_samples"].as_u64().or(r["n_samples"].as_u64()), Some(1149));
    let acc = r["accuracy"].as_f64().unwrap();
    // 1-NN on the same split: 0.686 (../shared/data/README.md); majority 0.51.
    assert!(acc > 0.70, "fusion-moe on unseen objects: {acc}");
    let m = json(&out.join("model.json"));
    assert_eq!(m["config"]["method"], "moe");
    assert_eq!(m["config"]["modalities"].as_array().unwrap().len(), 3, "index, middle, thumb");
    // Same seed, same model.
    let again = dir.path().join("again");
    ok(&["train", "--data", &spec, "--model", "fusion-moe", "--seed", "1", "--out", &again.display().to_string(), "--latency-calls", "50"]);
    assert_eq!(json(&again.join("report.json"))["confusion"], r["confusion"]);
    // The gate's weights under each degradation: a distribution over the three fingers.
    let rob = dir.path().join("rob");
    ok(&[
        "robustness",
        "--model",
        &o,
        "--data",
        &spec,
        "--scenarios",
        "0,N",
        "--sweep",
        "uniform:0:0.1:2",
        "--seed",
        "1",
        "--out",
        &rob.display().to_string(),
    ]);
    let rr = json(&rob.join("report.json"));
    let scen = rr["scenarios"].as_array().unwrap();
    assert_eq!(scen.len(), 2 * 7, "two scenarios x 7 finger subsets");
    for s in scen {
        let w: Vec<f64> = s["modality_weights"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        assert_eq!(w.len(), 3);
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-4, "{w:?}");
    }
    assert!(rob.join("heatmap.png").exists());
}

#[test]
fn fusion_reads_the_vulpi_wheel_at_its_own_rate() {
    let Some(d) = shared() else { return };
    let spec = format!("vulpi:{}?rates=native", d.join("vulpi_terrain").display());
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("late");
    let o = out.display().to_string();
    ok(&["train", "--data", &spec, "--model", "fusion-late", "--epochs", "3", "--seed", "1", "--out", &o, "--latency-calls", "20"]);
    let m = json(&out.join("model.json"));
    let st = &m["streams"][0];
    assert_eq!(st["name"], "wheel");
    let wheel_len = st["seq_len"].as_u64().unwrap();
    assert!((25..=27).contains(&wheel_len), "the wheel's own 15 Hz length, not the IMU's 85: {wheel_len}");
    assert_eq!(m["config"]["streams"][0]["channels"], 4);
    assert_eq!(m["channel_names"].as_array().unwrap().len(), 6, "the signal is the IMU alone");
    let acc = json(&out.join("report.json"))["accuracy"].as_f64().unwrap();
    assert!(acc > 0.5, "3 epochs on IMU + wheel: {acc} (4 classes)");
    // Degrading the wheel stream is a modality like any other.
    let rob = dir.path().join("rob");
    ok(&[
        "robustness",
        "--model",
        &o,
        "--data",
        &spec,
        "--scenarios",
        "0",
        "--sweep",
        "uniform:0:0.1:2",
        "--seed",
        "1",
        "--out",
        &rob.display().to_string(),
    ]);
    let rr = json(&rob.join("report.json"));
    let mods: Vec<String> = rr["scenarios"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["modalities"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect::<Vec<_>>().join("+"))
        .collect();
    assert_eq!(mods, ["imu", "wheel", "imu+wheel"]);
    let dead: Vec<f64> = rr["scenarios"].as_array().unwrap().iter().map(|s| s["accuracy"].as_f64().unwrap()).collect();
    assert!(dead[1] != acc || dead[0] != acc, "a dead sensor changes something: {dead:?}");
    // bench times the model with its stream.
    let bj = dir.path().join("bench.json");
    ok(&["bench", "--model", &o, "--calls", "10", "--json", &bj.display().to_string()]);
    assert!(json(&bj)["latency_us"]["median"].as_f64().unwrap() > 0.0);
    // Prediction from a data spec reads the wheel stream too.
    let lines = ok(&["predict", "--model", &o, "--input", &spec]);
    let first: Value = serde_json::from_str(lines.lines().next().unwrap()).unwrap();
    assert_eq!(first["probabilities"].as_array().unwrap().len(), 4);
    assert_eq!(lines.lines().count(), 5478);
    // A model of several clocks keeps no exemplar memory (its novelty is the energy), so it
    // judges each window alone: offline smoothing is refused for that reason, not for the live
    // stream's clock, which `--stream` refuses it for.
    let e = fails(&["predict", "--model", &o, "--input", &spec, "--novelty-window", "10"]);
    assert!(e.contains("--novelty-window") && e.contains("no stream calibration"), "{e}");
    assert!(fails(&["predict", "--model", &o, "--input", "-", "--stream"]).contains("own rate"));
    // Single-clock models and the classical comparison refuse streamed data, saying why.
    let x = dir.path().join("x").display().to_string();
    assert!(fails(&["train", "--data", &spec, "--model", "haptr-light", "--out", &x]).contains("own rate"));
    assert!(fails(&["compare", "--data", &spec, "--methods", "rocket", "--out", &x]).contains("own rate"));
    // A model that reads the wheel stream refuses data without it.
    let resampled = format!("vulpi:{}", d.join("vulpi_terrain").display());
    assert!(fails(&["eval", "--model", &o, "--data", &resampled]).contains("own rates [wheel]"));
}

#[test]
fn multilabel_fusion_trains_cross_validates_and_scores_auc() {
    let dir = tempfile::tempdir().unwrap();
    let data_dir = dir.path().join("data");
    std::fs::create_dir_all(&data_dir).unwrap();
    let spec = multilabel_npz(&data_dir);
    let out = dir.path().join("mid");
    let o = out.display().to_string();
    ok(&["train", "--data", &spec, "--model", "fusion-mid", "--seed", "2", "--epochs", "40", "--out", &o, "--latency-calls", "20"]);
    let r = json(&out.join("report.json"));
    let auc = r["auc"].as_f64().unwrap();
    assert!(auc > 0.9, "AUC-ROC {auc}");
    assert_eq!(r["per_label"].as_array().unwrap().len(), 3);
    assert!(r["subset_accuracy"].as_f64().unwrap() > 0.5);
    assert_eq!(json(&out.join("model.json"))["multi_label"], true);
    // The hold-out keeps every label on both sides (iterative stratification).
    for l in r["per_label"].as_array().unwrap() {
        assert!(l["support"].as_u64().unwrap() >= 15, "{l}");
        assert!(l["auc"].as_f64().is_some());
    }
    let lines = ok(&["predict", "--model", &o, "--input", &spec]);
    let first: Value = serde_json::from_str(lines.lines().next().unwrap()).unwrap();
    assert!(first["labels"].is_array(), "label sets: {first}");
    assert!(first["probabilities"].as_array().unwrap().iter().all(|p| (0.0..=1.0).contains(&p.as_f64().unwrap())));
    let lines = ok(&["predict", "--model", &o, "--input", &spec]);
    let first: Value = serde_json::from_str(lines.lines().next().unwrap()).unwrap();
    assert!(first["labels"].is_array(), "label sets: {first}");
    assert!(first["probabilities"].as_array().unwrap().iter().all(|p| (0.0..=1.0).contains(&p.as_f64().unwrap())));
    let ev = dir.path().join("ev");
    ok(&["eval", "--model", &o, "--data", &spec, "--out", &ev.display().to_string(), "--latency-calls", "10"]);
    assert_eq!(json(&ev.join("report.json"))["auc"], r["auc"], "eval reproduces the hold-out");
    let cv = dir.path().join("cv");
    ok(&[
        "cv",
        "--data",
        &spec,
        "--model",
        "fusion-late",
        "--folds",
        "3",
        "--epochs",
        "15",
        "--seed",
        "1",
        "--out",
        &cv.display().to_string(),
        "--latency-calls",
        "10",
    ]);
    let c = json(&cv.join("report.json"));
    assert_eq!(c["folds"].as_array().unwrap().len(), 3);
    assert!(c["mean_auc"].as_f64().unwrap() > 0.8, "{}", c["mean_auc"]);
    // A classifier trained on one class per sample cannot be scored on label sets.
    let bm = dir.path().join("single");
    let good = write(dir.path(), "good.ts", &tiny_ts(4, 40));
    ok(&[
        "train",
        "--data",
        &format!("ts:{good}"),
        "--model",
        "fusion-late",
        "--epochs",
        "1",
        "--out",
        &bm.display().to_string(),
        "--latency-calls",
        "5",
    ]);
    assert!(fails(&["eval", "--model", &bm.display().to_string(), "--data", &spec]).contains("one class per sample"));
}

#[test]
fn fusion_reads_a_png_image_modality_beside_a_time_series() {
    // Three classes told apart only by where a bright square sits in a 12 × 12 image; the time
    // series beside it is noise. The image encoder must carry the class.
    let dir = tempfile::tempdir().unwrap();
    let spec = image_npz(&dir.path().join("data"));
    let out = dir.path().join("m");
    ok(&[
        "train",
        "--data",
        &spec,
        "--model",
        "fusion-mid",
        "--epochs",
        "25",
        "--seed",
        "1",
        "--out",
        &out.display().to_string(),
        "--latency-calls",
        "10",
    ]);
    let acc = json(&out.join("report.json"))["accuracy"].as_f64().unwrap();
    assert!(acc > 0.9, "the image decides the class: {acc}");
    let m = json(&out.join("model.json"));
    assert_eq!(m["config"]["streams"][0]["image"], serde_json::json!([12, 12]));
    assert_eq!(m["streams"][0]["channel_names"], serde_json::json!(["gray"]));
}
