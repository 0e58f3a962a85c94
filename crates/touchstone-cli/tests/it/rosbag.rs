//! Bags in, predictions back to the robot's tools (issue 19): a model trained on `rosbag:` data,
//! a bag replayed through the streaming classifier into MCAP, and that MCAP read back by the
//! Python `mcap` package (not our code), every prediction equal to offline `predict` on the same
//! windows.

use crate::common::*;

/// HAPTR-Light trained for `epochs` on the two sqlite3 bags (windows every 1 s) → (bags, model).
fn bag_model(d: &Path, dir: &Path, epochs: usize) -> (PathBuf, PathBuf) {
    let bags = d.join("vulpi_bags_sqlite3");
    let model = dir.join("m");
    let data = format!("rosbag:{}?stride=1", bags.display());
    ok(&[
        "train",
        "--data",
        &data,
        "--model",
        "haptr-light",
        "--epochs",
        &epochs.to_string(),
        "--latency-calls",
        "10",
        "--out",
        model.to_str().unwrap(),
    ]);
    (bags, model)
}

const READ_BACK: &str = r#"
import json, sys
from mcap.reader import make_reader
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages(topics=["/touchstone/prediction"]):
        assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
        p = json.loads(message.data)
        assert message.log_time == p["stamp_ns"]
        print(json.dumps(p))
"#;

#[test]
fn a_replayed_bag_predicts_into_mcap_that_another_reader_reads_as_offline_predict_does() {
    let Some(d) = shared() else { return };
    let Some(python) = python_with(&["mcap"]) else { return };
    let dir = tempfile::tempdir().unwrap();
    let (bags, model) = bag_model(&d, dir.path(), 2);
    let m = model.to_str().unwrap();
    let out = dir.path().join("predictions.mcap");
    let summary: serde_json::Value = serde_json::from_str(
        ok(&["predict", "--model", m, "--input", &format!("rosbag:{}", bags.display()), "--stride", "5", "--out", out.to_str().unwrap()]).trim(),
    )
    .unwrap();
    assert_eq!(summary["bags"], 2);
    // The same windows offline: one piece per run, 1.7 s (the model's 85 steps) every 0.1 s (5).
    let offline = ok(&["predict", "--model", m, "--input", &format!("rosbag:{}?partition=100000&stride=0.1", bags.display())]);
    let read = std::process::Command::new(&python).args(["-c", READ_BACK, out.to_str().unwrap()]).output().unwrap();
    assert!(read.status.success(), "{}", String::from_utf8_lossy(&read.stderr));
    let replayed: Vec<serde_json::Value> = String::from_utf8(read.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let offline: Vec<serde_json::Value> = offline.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(replayed.len(), offline.len());
    assert_eq!(summary["windows"], replayed.len());
    assert!(replayed.len() > 500);
    for (i, (r, o)) in replayed.iter().zip(&offline).enumerate() {
        assert_eq!(r["class"], o["class"], "window {i}");
        let (rp, op) = (r["probabilities"].as_array().unwrap(), o["probabilities"].as_array().unwrap());
        for (a, b) in rp.iter().zip(op) {
            assert!((a.as_f64().unwrap() - b.as_f64().unwrap()).abs() < 1e-5, "window {i}: {rp:?} vs {op:?}");
        }
    }
    // Stamps increase within each bag, one stride (0.1 s) apart.
    let s: Vec<i64> = replayed.iter().map(|r| r["stamp_ns"].as_i64().unwrap()).collect();
    assert_eq!(s[1] - s[0], 100_000_000);
}

#[test]
fn a_replay_of_a_bag_whose_channels_are_not_the_models_is_refused() {
    let Some(d) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let (bags, model) = bag_model(&d, dir.path(), 1);
    let m = model.to_str().unwrap();
    let out = dir.path().join("p.mcap");
    let e = fails(&["predict", "--model", m, "--input", &format!("rosbag:{}?topics=/imu/data", bags.display()), "--out", out.to_str().unwrap()]);
    assert!(e.contains("the bag's channels") && e.contains("are not the model's"), "{e}");
    let e = fails(&["predict", "--model", m, "--input", "x.csv", "--out", out.to_str().unwrap()]);
    assert!(e.contains("the input must be a bag"), "{e}");
    assert!(!out.exists());
}

#[test]
fn five_fold_cv_on_the_bags_gives_the_folds_and_figures_of_the_csv_runs() {
    let Some(d) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let cv = |data: String, out: &str| {
        let out = dir.path().join(out);
        ok(&["cv", "--data", &data, "--model", "haptr-light", "--epochs", "1", "--latency-calls", "10", "--out", out.to_str().unwrap()]);
        json(&out.join("report.json"))
    };
    let csv = cv(format!("vulpi:{}?stride=0.5", d.join("vulpi_terrain").display()), "csv");
    let bags = cv(format!("rosbag:{}?stride=0.5", d.join("vulpi_bags").display()), "bags");
    let folds =
        |r: &serde_json::Value| r["folds"].as_array().unwrap().iter().map(|f| (f["accuracy"].clone(), f["confusion"].clone())).collect::<Vec<_>>();
    assert_eq!(folds(&csv).len(), 5);
    assert_eq!(folds(&csv), folds(&bags), "the same folds (confusion matrices) and the same figures");
    assert_eq!(csv["mean_accuracy"], bags["mean_accuracy"]);
}

#[test]
fn a_minirocket_folder_replays_a_bag_as_it_predicts_offline() {
    let Some(d) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let bags = d.join("vulpi_bags_sqlite3");
    let model = dir.path().join("minirocket");
    let m = model.to_str().unwrap();
    ok(&["train", "--data", &format!("rosbag:{}?stride=1", bags.display()), "--model", "minirocket", "--latency-calls", "10", "--out", m]);
    let out = dir.path().join("predictions.jsonl");
    let summary: serde_json::Value = serde_json::from_str(
        ok(&["predict", "--model", m, "--input", &format!("rosbag:{}", bags.display()), "--stride", "5", "--out", out.to_str().unwrap()]).trim(),
    )
    .unwrap();
    let offline: Vec<serde_json::Value> =
        ok(&["predict", "--model", m, "--input", &format!("rosbag:{}?partition=100000&stride=0.1", bags.display())])
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
    let replayed: Vec<serde_json::Value> = std::fs::read_to_string(&out).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!((replayed.len(), summary["windows"].as_u64().unwrap() as usize), (offline.len(), offline.len()));
    assert!(replayed.len() > 500);
    for (i, (r, o)) in replayed.iter().zip(&offline).enumerate() {
        assert_eq!((&r["class"], &r["probabilities"]), (&o["class"], &o["probabilities"]), "window {i}");
    }
}
