//! `touchstone simulate` and `touchstone demo` end to end, on real MuJoCo (the `mujoco` feature).
#![cfg(feature = "mujoco")]

use serde_json::Value;
use std::process::Command;

fn touchstone(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_touchstone")).env("RAYON_NUM_THREADS", "1").args(args).output().expect("run touchstone")
}

fn ok(args: &[&str]) -> String {
    let o = touchstone(args);
    assert!(o.status.success(), "touchstone {args:?} failed:\n{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

#[test]
fn simulate_writes_npz_directories_the_other_commands_read() {
    let dir = tempfile::tempdir().unwrap();
    let terrain = dir.path().join("terrain");
    let out = ok(&["simulate", "terrain", "--episodes", "32", "--seed", "1", "--out", terrain.to_str().unwrap()]);
    assert!(out.contains("episodes/s"), "throughput not printed: {out}");
    let inspect = ok(&["inspect", &format!("npz:{}", terrain.display())]);
    assert!(inspect.contains("force") && inspect.contains("torque") && inspect.contains("pvc"), "{inspect}");

    let gripper = dir.path().join("gripper");
    let out = ok(&["simulate", "gripper", "--shapes", "box,ball", "--episodes", "8", "--seed", "1", "--out", gripper.to_str().unwrap()]);
    assert!(out.contains("mean |a|") && out.contains("episodes/s"), "{out}");
    let inspect = ok(&["inspect", &format!("npz:{}", gripper.display())]);
    assert!(inspect.contains("Regression") && inspect.contains("12"), "{inspect}");

    let o = touchstone(&["simulate", "gripper", "--shapes", "cube", "--episodes", "1", "--out", gripper.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("unknown shape `cube`") && !err.contains("panicked"), "{err}");
}

#[test]
fn quick_demo_trains_a_real_model_and_writes_the_report_folder() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let stdout = ok(&["demo", "--quick", "--out", out.to_str().unwrap()]);
    assert!(stdout.contains(out.to_str().unwrap()), "the report path is not printed: {stdout}");
    let r: Value = serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    // The same fields as `train`'s report.
    for field in
        ["model", "data", "split", "accuracy", "acc_min", "acc_min_class", "macro_f1", "per_class", "confusion", "params", "latency_us", "training"]
    {
        assert!(r.get(field).is_some(), "report.json lacks `{field}`");
    }
    assert_eq!(r["model"], "haptr2-light");
    let acc = r["accuracy"].as_f64().unwrap();
    // 8 balanced classes: chance is 0.125.
    assert!(acc >= 0.45, "quick demo accuracy {acc} is not far above chance");
    let sweep = r["noise_sweep"].as_array().unwrap();
    for m in ["force", "torque", "all"] {
        assert!(sweep.iter().any(|p| p["modality"] == m), "no sweep over {m}");
    }
    let at =
        |m: &str, level: f64| sweep.iter().find(|p| p["modality"] == m && p["level"].as_f64() == Some(level)).unwrap()["accuracy"].as_f64().unwrap();
    assert_eq!(at("all", 0.0), acc, "the clean point of the sweep is the test accuracy");
    assert!(at("all", 1.0) < acc - 0.1, "noise of one SD on every channel should cost accuracy");
    for f in ["report.md", "confusion.png", "noise.png", "model/model.json", "data/data.npz"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
}

/// The floor: a stiffness regressor trained on simulated squeezes predicts k of fresh
/// episodes of the same simulator (other seed) with MAPE under 10 %. (CNN-LSTM: 4.6 % after 60
/// epochs on 1200 episodes in a trial run, the pure CNN 8.4 %: the thesis's ranking. With the
/// forget gate's bias at 1 the LSTM leaves the mean-prediction plateau after 3 epochs instead of
/// 10: 15 epochs gave 6.4 %, where 30 had given 5.7 % before.)
#[test]
fn cnn_lstm_trained_on_simulated_squeezes_predicts_fresh_stiffness_within_ten_percent() {
    let dir = tempfile::tempdir().unwrap();
    let (train, fresh, model) = (dir.path().join("train"), dir.path().join("fresh"), dir.path().join("cnn-lstm"));
    ok(&["simulate", "gripper", "--shapes", "box", "--episodes", "1200", "--seed", "11", "--out", train.to_str().unwrap()]);
    ok(&["simulate", "gripper", "--shapes", "box", "--episodes", "100", "--seed", "12", "--out", fresh.to_str().unwrap()]);
    ok(&[
        "train",
        "--data",
        &format!("npz:{}", train.display()),
        "--model",
        "cnn-lstm",
        "--epochs",
        "15",
        "--latency-calls",
        "10",
        "--out",
        model.to_str().unwrap(),
    ]);
    let out = dir.path().join("eval");
    ok(&[
        "eval",
        "--model",
        model.to_str().unwrap(),
        "--data",
        &format!("npz:{}", fresh.display()),
        "--split",
        "all",
        "--out",
        out.to_str().unwrap(),
    ]);
    let r: Value = serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let (mae, mape) = (r["mae"].as_f64().unwrap(), r["mape"].as_f64().unwrap());
    assert_eq!(r["n_samples"], 100);
    assert!(mape < 10.0, "MAPE {mape:.2} % (MAE {mae:.1} N/m) on fresh episodes");
}
