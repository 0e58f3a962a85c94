//! The `touchstone` command line, end to end: the contract's commands, flags and report
//! fields, the accuracy floors on real data, and one-line errors for bad input.

use serde_json::Value;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_touchstone"));
    c.env("RAYON_NUM_THREADS", "1");
    c
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("run touchstone")
}

fn ok(args: &[&str]) -> String {
    let o = run(args);
    assert!(o.status.success(), "touchstone {args:?} failed:\n{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

/// Runs a command that must fail; returns its one-line error.
fn fails(args: &[&str]) -> String {
    let o = run(args);
    assert!(!o.status.success(), "touchstone {args:?} should fail");
    let err = String::from_utf8(o.stderr).unwrap();
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(lines.len(), 1, "one error line, got:\n{err}");
    assert!(!err.contains("panicked"), "no panic:\n{err}");
    lines[0].to_string()
}

fn json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))).unwrap()
}

fn shared() -> Option<PathBuf> {
    touchstone_data::shared::data_dir()
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

/// A small two-class `.ts` problem: class b has a bump in its second half.
fn tiny_ts(dims: usize, n: usize) -> String {
    let mut s = format!("@problemName tiny\n@dimensions {dims}\n@classLabel true a b\n@data\n");
    for i in 0..n {
        let cls = i % 2;
        let dim: Vec<String> = (0..dims)
            .map(|d| {
                (0..12)
                    .map(|t| format!("{:.3}", ((t + d + i) % 5) as f32 * 0.1 + if cls == 1 && t > 6 { 2.0 } else { 0.0 }))
                    .collect::<Vec<_>>()
                    .join(",")
            })
            .collect();
        s += &format!("{}:{}\n", dim.join(":"), if cls == 0 { "a" } else { "b" });
    }
    s
}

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
fn bench_untrained_architecture_json() {
    let dir = tempfile::tempdir().unwrap();
    let j = dir.path().join("b.json");
    ok(&["bench", "--model", "haptr2-light", "--shape", "160x6", "--classes", "8", "--calls", "50", "--json", j.to_str().unwrap()]);
    let b = json(&j);
    assert_eq!(b["params"], 13_268);
    assert!(b["latency_us"]["median"].as_f64().unwrap() > 0.0);
    assert!(b["throughput_per_s"].as_f64().unwrap() > 0.0);
    // The contract: the fast path's figures, and burn's beside them with the same fields.
    assert_eq!(b["path"], "fast");
    for k in ["median", "p99"] {
        assert!(b["burn"]["latency_us"][k].as_f64().unwrap() > 0.0);
    }
    assert!(b["burn"]["throughput_per_s"].as_f64().unwrap() > 0.0);
    assert!(b["latency_ratio"].as_f64().unwrap() > 0.0);
    let text = ok(&["bench", "--model", "haptr-light", "--shape", "160x6", "--calls", "20"]);
    assert!(text.contains("ratio"), "{text}");
    assert!(text.contains("12568 params"), "{text}");
    // Every other family has a fast path too, reported with burn's beside it.
    for model in ["tcn-light", "cnn-rnn", "cnn-lstm", "fusion-moe"] {
        ok(&["bench", "--model", model, "--shape", "40x6", "--classes", "3", "--calls", "10", "--json", j.to_str().unwrap()]);
        let b = json(&j);
        assert_eq!(b["path"], "fast", "{model}");
        assert!(b["burn"]["latency_us"]["median"].as_f64().unwrap() > 0.0, "{model}");
        assert!(b["throughput_per_s"].as_f64().unwrap() > 0.0, "{model}");
    }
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
fn compare_writes_the_contract_table_on_basic_motions() {
    let Some(d) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cmp");
    let data = format!("ts:{}", d.join("BasicMotions").display());
    // Raw inputs, as the published figures; by default the classical methods are standardised.
    ok(&["compare", "--data", &data, "--methods", "minirocket,1nn-dtw", "--raw", "--out", out.to_str().unwrap()]);
    let r = json(&out.join("report.json"));
    assert_eq!(r["classical_inputs"], "raw");
    let methods = r["methods"].as_array().unwrap();
    assert_eq!(methods.iter().map(|m| m["name"].as_str().unwrap()).collect::<Vec<_>>(), ["minirocket", "1nn-dtw"]);
    for m in methods {
        for f in ["accuracy", "acc_min", "params", "train_s"] {
            assert!(m[f].is_number(), "{}: `{f}` missing", m["name"]);
        }
        assert!(m["latency_us"]["median"].as_f64().unwrap() > 0.0 && m["latency_us"]["p99"].is_number());
    }
    // BasicMotions' own split: 1-NN DTW_D is 0.975 (published), MiniROCKET reaches the floor.
    assert_eq!(methods[1]["accuracy"].as_f64().unwrap(), 0.975);
    assert!(methods[0]["accuracy"].as_f64().unwrap() >= 0.975);
    for f in ["report.md", "accuracy_latency.png", "accuracy_params.png"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let e = fails(&["compare", "--data", &data, "--methods", "rocket,bogus", "--out", out.to_str().unwrap()]);
    assert!(e.contains("unknown method `bogus`"), "{e}");
}

#[test]
fn robustness_writes_the_contract_report_deterministically() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let data = format!("ts:{}?modalities=left:0-2,right:3-5", write(d, "tiny.ts", &tiny_ts(6, 40)));
    let model = d.join("m").display().to_string();
    ok(&["train", "--data", &data, "--model", "haptr2-light", "--out", &model, "--epochs", "3", "--latency-calls", "10"]);
    let rob = |out: &str| {
        ok(&[
            "robustness",
            "--model",
            &model,
            "--data",
            &data,
            "--scenarios",
            "N,U,0,RN,RU",
            "--sweep",
            "uniform:0:0.25:11",
            "--payload",
            "0:2:3",
            "--force-channels",
            "0,1,2",
            "--out",
            out,
        ])
    };
    let (a, b) = (d.join("r1").display().to_string(), d.join("r2").display().to_string());
    rob(&a);
    rob(&b);
    let ra = std::fs::read_to_string(Path::new(&a).join("report.json")).unwrap();
    assert_eq!(ra, std::fs::read_to_string(Path::new(&b).join("report.json")).unwrap(), "same seed, same report");
    let r: Value = serde_json::from_str(&ra).unwrap();
    let clean = r["clean_accuracy"].as_f64().unwrap();
    let eval: Value = json(&Path::new(&model).join("report.json"));
    assert_eq!(clean, eval["accuracy"].as_f64().unwrap(), "clean accuracy is the held-out accuracy");
    let sc = r["scenarios"].as_array().unwrap();
    assert_eq!(sc.len(), 5 * 3, "five scenarios × three modality subsets");
    for s in sc {
        assert!(s["scenario"].is_string() && s["modalities"].is_array() && s["level"].is_number());
        let acc = s["accuracy"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&acc));
    }
    // Every channel dead: all inputs are the same, so one class is predicted for all 8
    // (stratified, 4 + 4) test samples.
    let dead = sc.iter().find(|s| s["scenario"] == "0" && s["modalities"].as_array().unwrap().len() == 2).unwrap();
    assert_eq!(dead["accuracy"].as_f64().unwrap(), 0.5);
    let sweeps = r["sweeps"].as_array().unwrap();
    assert_eq!(sweeps.len(), 3, "each modality alone and both");
    for c in sweeps {
        let pts = c["points"].as_array().unwrap();
        assert_eq!(pts.len(), 11);
        assert_eq!(pts[0]["accuracy"].as_f64().unwrap(), clean, "no noise is the clean set");
    }
    assert_eq!(r["payload"]["points"].as_array().unwrap().len(), 3);
    assert!(r["modality_weights"]["per_step"].as_array().unwrap().len() > 0, "HAPTR2 reports its modality weights");
    for f in ["heatmap.png", "sweep-uniform.png", "payload.png", "weights-per-step.png", "report.md"] {
        assert!(Path::new(&a).join(f).exists(), "{f}");
    }
    // Bad flags are one-line errors that say what was expected.
    let out = d.join("bad").display().to_string();
    assert!(fails(&["robustness", "--model", &model, "--data", &data, "--payload", "0:2:3", "--out", &out]).contains("no `force` modality"));
    assert!(fails(&["robustness", "--model", &model, "--data", &data, "--sweep", "pink:0:1:3", "--out", &out]).contains("unknown kind `pink`"));
    assert!(fails(&["robustness", "--model", &model, "--data", &data, "--scenarios", "N,Q", "--out", &out]).contains("unknown degradation `Q`"));
}

#[test]
fn ablation_finds_the_modality_that_carries_the_class() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Channels 0-1 ("left") are class-free patterns; channels 2-3 ("right") carry a step for class b.
    let mut ts = String::from("@problemName abl\n@dimensions 4\n@classLabel true a b\n@data\n");
    for i in 0..60 {
        let cls = i % 2;
        let dims: Vec<String> = (0..4)
            .map(|dim| {
                (0..12)
                    .map(|t| {
                        let v = if dim < 2 {
                            ((t * 7 + i * 3 + dim * 5) % 11) as f32 * 0.2
                        } else {
                            ((t + i) % 3) as f32 * 0.05 + if cls == 1 && t > 5 { 1.5 } else { 0.0 }
                        };
                        format!("{v:.3}")
                    })
                    .collect::<Vec<_>>()
                    .join(",")
            })
            .collect();
        ts += &format!("{}:{}\n", dims.join(":"), if cls == 0 { "a" } else { "b" });
    }
    let data = format!("ts:{}?modalities=left:0-1,right:2-3", write(d, "abl.ts", &ts));
    let out = d.join("abl").display().to_string();
    ok(&["ablation", "--data", &data, "--model", "haptr-light", "--epochs", "40", "--latency-calls", "5", "--out", &out]);
    let r = json(&Path::new(&out).join("report.json"));
    let rows = r["ablation"].as_array().unwrap();
    assert_eq!(rows.len(), 3, "each modality alone, then both");
    assert_eq!(r["leading_modality"], "right");
    let acc = |i: usize| rows[i]["accuracy"].as_f64().unwrap();
    assert!(acc(1) >= 0.9 && acc(2) >= 0.9, "right alone {} / both {}", acc(1), acc(2));
    assert!(acc(0) <= 0.8, "left alone carries no class information, got {}", acc(0));
    assert_eq!(rows[0]["channels"], 2);
    assert!(Path::new(&out).join("right").join("report.json").exists(), "each model is kept");
    let one = format!("ts:{}", write(d, "one.ts", &tiny_ts(2, 10)));
    assert!(fails(&["ablation", "--data", &one, "--model", "haptr-light", "--out", &out]).contains("at least 2 are needed"));
    assert!(fails(&["train", "--data", &data, "--model", "haptr-light", "--augment", "degrade=0.3", "--out", &out]).contains("--leading-modality"));
    assert!(fails(&["train", "--data", &data, "--model", "haptr-light", "--augment", "degrade=0.3", "--leading-modality", "up", "--out", &out])
        .contains("only left, right"));
}

/// A univariate regression `.ts` problem: the target is the series' level (plus a ramp).
fn level_ts(n: usize) -> String {
    let mut s = String::from("@problemName level\n@univariate true\n@targetlabel true\n@data\n");
    for i in 0..n {
        let level = (i * 37 % 100) as f32 / 10.0;
        let series: Vec<String> = (0..24).map(|t| format!("{:.3}", level + ((t * 5 + i) % 7) as f32 * 0.05)).collect();
        s += &format!("{}:{level:.3}\n", series.join(","));
    }
    s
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
fn sim2real_scores_every_n_on_the_same_real_samples() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let sim = format!("ts:{}", write(d, "sim.ts", &level_ts(80)));
    // The "real" domain: the same problem with every reading shifted by 0.5.
    let shifted: String = level_ts(60)
        .lines()
        .map(|l| match l.rsplit_once(':') {
            Some((series, y)) if !l.starts_with('@') => {
                let s: Vec<String> = series.split(',').map(|v| format!("{:.3}", v.parse::<f32>().unwrap() + 0.5)).collect();
                format!("{}:{y}\n", s.join(","))
            }
            _ => format!("{l}\n"),
        })
        .collect();
    let real = format!("ts:{}", write(d, "real.ts", &shifted));
    let out = d.join("s2r").display().to_string();
    ok(&["sim2real", "--data", &sim, "--real", &real, "--model", "cnn", "--n", "0,20", "--epochs", "3", "--latency-calls", "5", "--out", &out]);
    let r = json(&Path::new(&out).join("report.json"));
    assert_eq!(r["real_test_samples"], 40, "60 real samples, 20 reserved for the largest N");
    let curve = r["curve"].as_array().unwrap();
    assert_eq!(curve.iter().map(|c| c["n"].as_u64().unwrap()).collect::<Vec<_>>(), [0, 20]);
    assert!(curve.iter().all(|c| c["mae"].is_number() && c["mape"].is_number()));
    assert!(Path::new(&out).join("curve.png").exists() && Path::new(&out).join("n-20").join("report.json").exists());
    assert!(
        fails(&["sim2real", "--data", &sim, "--real", &real, "--model", "cnn", "--n", "0,55", "--out", &out]).contains("fewer than 10 to test on")
    );
}

#[test]
fn compare_on_a_real_valued_target_reports_rmse_mae_mape() {
    let Some(d) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cmp");
    let data = format!("ts:{}", d.join("Covid3Month").display());
    ok(&["compare", "--data", &data, "--methods", "minirocket,1nn-dtw", "--raw", "--out", out.to_str().unwrap()]);
    let r = json(&out.join("report.json"));
    assert_eq!(r["task"], "regression");
    for m in r["methods"].as_array().unwrap() {
        for f in ["rmse", "mae", "mape", "params", "train_s"] {
            assert!(m[f].is_number(), "{}: `{f}` missing", m["name"]);
        }
    }
    // 1-NN DTW on the default split: published RMSE 0.0522.
    assert!((r["methods"][1]["rmse"].as_f64().unwrap() - 0.0522).abs() < 0.004);
    let e = fails(&["compare", "--data", &data, "--methods", "haptr2-light", "--out", out.to_str().unwrap()]);
    assert!(e.contains("for a real-valued target"), "{e}");
}

/// k-means (Euclidean) on the UCR sets, fitted on the train split and scored on the test split
/// with z-normalised series, against Holder, Middlehurst & Bagnall (2023), `ed` column of
/// ../shared/data/published_results/distance_based_clustering_2023.
#[test]
fn kmeans_on_ucr_matches_the_published_clustering_accuracy() {
    let Some(d) = shared() else { return };
    let published = std::fs::read_to_string(d.join("published_results/distance_based_clustering_2023/TEST_clacc_normalised.csv")).unwrap();
    let header: Vec<&str> = published.lines().next().unwrap().split(',').collect();
    let ed = header.iter().position(|h| *h == "ed").unwrap();
    let dir = tempfile::tempdir().unwrap();
    for set in ["ArrowHead", "GunPoint", "ItalyPowerDemand", "OSULeaf"] {
        let want: f64 = published.lines().find(|l| l.starts_with(&format!("{set},"))).unwrap().split(',').nth(ed).unwrap().parse().unwrap();
        let out = dir.path().join(set);
        ok(&[
            "cluster",
            "--data",
            &format!("ts:{}", d.join(set).display()),
            "--method",
            "kmeans",
            "--scale",
            "series",
            "--seeds",
            "2",
            "--out",
            out.to_str().unwrap(),
        ]);
        let r = json(&out.join("report.json"));
        assert_eq!((r["fit_on"].as_str(), r["scored_on"].as_str()), (Some("train"), Some("test")));
        let m = &r["methods"][0];
        let got = m["accuracy"].as_f64().unwrap();
        assert!((got - want).abs() < 0.03, "{set}: k-means accuracy {got:.4}, published {want:.4}");
        assert_eq!(m["seeds"].as_array().unwrap().len(), 2);
        for f in ["nmi", "purity", "ari", "silhouette"] {
            assert!(m[f].as_f64().unwrap().is_finite(), "{set}: {f}");
        }
    }
}

/// The contract of `cluster` on BiGS V2 (51 objects pooled): every baseline's row with the five
/// scores, t-SNE pictures, the same numbers from the same seed; bad requests fail in one line.
#[test]
fn cluster_reports_every_baseline_on_bigs_and_rejects_bad_requests() {
    let Some(d) = shared() else { return };
    let spec = format!("bigs2:{}?label=object&split=pooled", d.join("bigs_v2").display());
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("a");
    let methods = "kmeans,gmm,birch,agglomerative,ward";
    ok(&["cluster", "--data", &spec, "--method", methods, "--clusters", "51", "--out", out.to_str().unwrap()]);
    let r = json(&out.join("report.json"));
    assert_eq!(r["n_fit"], 5831);
    let rows = r["methods"].as_array().unwrap();
    assert_eq!(rows.iter().map(|m| m["name"].as_str().unwrap()).collect::<Vec<_>>().join(","), methods);
    for m in rows {
        for f in ["accuracy", "nmi", "purity", "ari", "silhouette"] {
            let v = m[f].as_f64().unwrap();
            assert!((-1.0..=1.0).contains(&v), "{}: {f} {v}", m["name"]);
        }
        // Far above chance (1/51 ≈ 0.02 accuracy, NMI ≈ 0) and, on these readings, far below
        // what a supervised classifier reaches: k-means scores ≈ 0.14 / NMI 0.31 (scikit-learn alike).
        let name = m["name"].as_str().unwrap();
        if name != "agglomerative" {
            assert!(m["accuracy"].as_f64().unwrap() > 0.10 && m["nmi"].as_f64().unwrap() > 0.25, "{name}: {m}");
        }
        assert!(out.join(format!("tsne-input-{name}.png")).exists());
    }
    assert!(out.join("tsne-input-labels.png").exists() && out.join("report.md").exists());
    // Same seed, same scores.
    let again = dir.path().join("b");
    ok(&["cluster", "--data", &spec, "--method", "kmeans,birch", "--clusters", "51", "--out", again.to_str().unwrap()]);
    let r2 = json(&again.join("report.json"));
    for (i, name) in ["kmeans", "birch"].iter().enumerate() {
        let a = rows.iter().find(|m| m["name"] == *name).unwrap();
        for f in ["accuracy", "nmi", "purity", "ari", "silhouette"] {
            assert_eq!(a[f], r2["methods"][i][f], "{name} {f}");
        }
    }
    let o = dir.path().join("c");
    let o = o.to_str().unwrap();
    assert!(fails(&["cluster", "--data", &spec, "--method", "kmeans,dbscan", "--out", o]).contains("unknown clustering method `dbscan`"));
    assert!(fails(&["cluster", "--data", &spec, "--method", "kmeans", "--clusters", "0", "--out", o]).contains("expected 1 ≤ clusters ≤ rows"));
    assert!(fails(&["cluster", "--data", &spec, "--method", "kmeans", "--scale", "zscore", "--out", o]).contains("expected none, standard"));
    assert!(fails(&["silhouette", "--data", &spec, "--method", "kmeans", "--clusters", "1..3", "--out", o]).contains("--clusters `1..3`"));
    let ragged = format!("ts:{}", d.join("PickupGestureWiimoteZ").display());
    assert!(fails(&["cluster", "--data", &ragged, "--method", "kmeans", "--out", o]).contains("equal-length signals"));
}

/// `silhouette` scores each cluster count and draws each; DEC runs through `cluster` on a time
/// series (convolutional autoencoder) and on raw signals.
#[test]
fn silhouette_per_cluster_count_and_dec_on_a_time_series() {
    let Some(d) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s");
    let gun = format!("ts:{}", d.join("GunPoint").display());
    ok(&["silhouette", "--data", &gun, "--method", "kmeans", "--scale", "series", "--clusters", "2..4", "--out", out.to_str().unwrap()]);
    let r = json(&out.join("report.json"));
    let rows = r["rows"].as_array().unwrap();
    assert_eq!(rows.iter().map(|x| x["clusters"].as_u64().unwrap()).collect::<Vec<_>>(), [2, 3, 4]);
    for k in 2..=4 {
        assert!(out.join(format!("silhouette-k{k}.png")).exists());
    }
    assert!(out.join("silhouette.png").exists());
    let dec = dir.path().join("dec");
    ok(&[
        "cluster",
        "--data",
        &gun,
        "--method",
        "dec-latent,dec-raw",
        "--scale",
        "series",
        "--dec-epochs",
        "20",
        "--dec-steps",
        "400",
        "--out",
        dec.to_str().unwrap(),
    ]);
    let r = json(&dec.join("report.json"));
    for m in r["methods"].as_array().unwrap() {
        // Two classes: any grouping matches at least half the test series.
        assert!(m["accuracy"].as_f64().unwrap() >= 0.5, "{m}");
    }
}

/// Trains (or reads) a BiGS V2 slip model; `None` (with a notice) outside CI without ../shared.
fn bigs_spec() -> Option<String> {
    shared().map(|d| format!("bigs2:{}?label=slipped", d.join("bigs_v2").display()))
}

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
    // Single-clock models and the classical comparison refuse streamed data, saying why.
    let x = dir.path().join("x").display().to_string();
    assert!(fails(&["train", "--data", &spec, "--model", "haptr-light", "--out", &x]).contains("own rate"));
    assert!(fails(&["compare", "--data", &spec, "--methods", "rocket", "--out", &x]).contains("own rate"));
    // A model that reads the wheel stream refuses data without it.
    let resampled = format!("vulpi:{}", d.join("vulpi_terrain").display());
    assert!(fails(&["eval", "--model", &o, "--data", &resampled]).contains("own rates [wheel]"));
}

/// A generated multi-label set: label `a` = a bump in modality one, `b` = a bump in modality
/// two, `c` = modality one's level is raised; each present with probability about 0.4.
fn multilabel_npz(dir: &Path) -> String {
    use ndarray::{Array2, Array3};
    let (n, t, c) = (300usize, 16usize, 4usize);
    let mut x = Array3::<f32>::zeros((n, t, c));
    let mut y = Array2::<u8>::zeros((n, 3));
    let mut state = 12345u64;
    let mut next = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((state >> 33) as f64) / (1u64 << 31) as f64
    };
    for i in 0..n {
        for l in 0..3 {
            y[[i, l]] = (next() < 0.4) as u8;
        }
        for s in 0..t {
            for ch in 0..c {
                let mut v = (next() as f32 - 0.5) * 0.6;
                if ch < 2 && y[[i, 0]] == 1 && (5..10).contains(&s) {
                    v += 1.5;
                }
                if ch >= 2 && y[[i, 1]] == 1 && (8..13).contains(&s) {
                    v += 1.5;
                }
                if ch < 2 && y[[i, 2]] == 1 {
                    v += 0.8;
                }
                x[[i, s, ch]] = v;
            }
        }
    }
    let manifest = touchstone_data::formats::npz::Manifest {
        name: Some("multi".into()),
        task: Some(touchstone_data::TaskKind::MultiLabel),
        channels: Some(vec!["p".into(), "q".into(), "r".into(), "s".into()]),
        classes: Some(vec!["a".into(), "b".into(), "c".into()]),
        modalities: vec![
            touchstone_data::formats::npz::ManifestModality {
                name: "one".into(),
                channels: vec![touchstone_data::formats::npz::ChannelRef::Index(0), touchstone_data::formats::npz::ChannelRef::Index(1)],
            },
            touchstone_data::formats::npz::ManifestModality {
                name: "two".into(),
                channels: vec![touchstone_data::formats::npz::ChannelRef::Index(2), touchstone_data::formats::npz::ChannelRef::Index(3)],
            },
        ],
        ..Default::default()
    };
    touchstone_data::formats::npz::write(dir, &x, touchstone_data::formats::npz::WriteTargets::Labels(&y), None, &manifest).unwrap();
    format!("npz:{}", dir.display())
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
    use ndarray::Array3;
    use touchstone_data::formats::npz::{self, Manifest, ManifestImages, WriteTargets};
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().join("data");
    std::fs::create_dir_all(d.join("img")).unwrap();
    let n = 150usize;
    let mut x = Array3::<f32>::zeros((n, 10, 2));
    let mut state = 99u64;
    let mut next = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((state >> 33) as f64 / (1u64 << 31) as f64) as f32
    };
    let mut y = Vec::with_capacity(n);
    let mut list = String::new();
    for i in 0..n {
        let k = i % 3;
        y.push(k as i64);
        for v in x.slice_mut(ndarray::s![i, .., ..]).iter_mut() {
            *v = next() - 0.5;
        }
        let mut px: Vec<u8> = (0..144).map(|_| (next() * 60.0) as u8).collect();
        let (r0, c0) = [(1usize, 1usize), (1, 7), (7, 4)][k];
        for r in r0..r0 + 4 {
            for c in c0..c0 + 4 {
                px[r * 12 + c] = 200 + (next() * 55.0) as u8;
            }
        }
        let name = format!("img/{i:03}.png");
        touchstone_data::formats::image::write_png(&d.join(&name), 12, 12, 1, &px).unwrap();
        list += &format!("{name}\n");
    }
    std::fs::write(d.join("cam.txt"), list).unwrap();
    let manifest = Manifest {
        classes: Some(vec!["left".into(), "right".into(), "low".into()]),
        images: vec![ManifestImages { name: "cam".into(), files: vec![], list: Some("cam.txt".into()) }],
        ..Default::default()
    };
    npz::write(&d, &x, WriteTargets::Classes(&y), None, &manifest).unwrap();
    let spec = format!("npz:{}", d.display());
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

#[test]
fn streaming_ten_thousand_steps_matches_offline_prediction_of_the_same_windows() {
    let Some(s) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m");
    let o = out.display().to_string();
    let data = format!("ts:{}/BasicMotions?modalities=acc:0-2,gyro:3-5", s.display());
    ok(&["train", "--data", &data, "--model", "haptr2-light", "--epochs", "5", "--seed", "3", "--out", &o, "--latency-calls", "10"]);
    // 10,000 rows: the test samples' rows one after another (so windows straddle samples).
    let ds = touchstone_data::load(&data).unwrap();
    let rows: Vec<Vec<f32>> = ds
        .samples
        .iter()
        .filter(|x| x.partition == Some(touchstone_data::Partition::Test))
        .flat_map(|x| (0..x.signal.len()).map(|t| x.signal.row(t).to_vec()).collect::<Vec<_>>())
        .cycle()
        .take(10_000)
        .collect();
    let text = |r: &Vec<f32>| r.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(",");
    let (t, stride) = (100usize, 25usize);
    let mut child = bin()
        .args(["predict", "--model", &o, "--input", "-", "--stream", "--stride", &stride.to_string()])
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
    assert!(so.status.success());
    let streamed: Vec<Value> = String::from_utf8(so.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    // Windows end at steps 100, 125, ..., 10000.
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
    let csv_p = write(dir.path(), "windows.csv", &csv);
    let offline: Vec<Value> = ok(&["predict", "--model", &o, "--input", &csv_p]).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(offline.len(), ends.len());
    for (a, b) in streamed.iter().zip(&offline) {
        assert_eq!(a["class"], b["class"], "window ending at {}", a["step"]);
        let pa: Vec<f64> = a["probabilities"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let pb: Vec<f64> = b["probabilities"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        assert!(pa.iter().zip(&pb).all(|(x, y)| (x - y).abs() < 1e-6), "{pa:?} vs {pb:?}");
        assert_eq!(a["modality_weights"].as_array().unwrap().len(), t, "per-step weights of HAPTR2");
        assert!(a["latency_us"].as_f64().unwrap() > 0.0);
    }
}
