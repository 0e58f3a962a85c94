//! Unknown inputs (issue 35): a classifier's predictions carry a novelty score (the energy of
//! its logits), its threshold is calibrated at training on the validation split, and above it
//! `predict` says `unknown` unless `--no-unknown`.

use crate::common::*;

/// The area under the ROC curve of `scores` for telling `positive` ones from the rest (ties
/// count half).
fn auroc(scores: &[f64], positive: &[bool]) -> f64 {
    let (mut pairs, mut above) = (0.0, 0.0);
    for (a, &pa) in scores.iter().zip(positive) {
        for (b, &pb) in scores.iter().zip(positive) {
            if pa && !pb {
                pairs += 1.0;
                above += if a > b {
                    1.0
                } else if a == b {
                    0.5
                } else {
                    0.0
                };
            }
        }
    }
    above / pairs
}

#[test]
fn an_activity_the_model_never_saw_is_called_unknown_and_no_unknown_gives_the_known_classes() {
    let Some(d) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let bm = d.join("BasicMotions");
    let train = write(dir.path(), "three.ts", &only_classes(&bm.join("BasicMotions_TRAIN.ts"), &["Standing", "Running", "Walking"]));
    let model = dir.path().join("m");
    let m = model.to_str().unwrap();
    ok(&["train", "--data", &format!("ts:{train}"), "--model", "haptr-light", "--seed", "3", "--latency-calls", "1", "--out", m]);
    let manifest = json(&model.join("model.json"));
    let novelty = &manifest["novelty"];
    assert_eq!(novelty["score"], "energy");
    assert_eq!(novelty["false_alarm_rate"], 0.05);
    // 30 training series, 15 % of each class's ten held out for validation (one each): the
    // threshold is the largest of their three scores.
    assert_eq!(novelty["calibration_samples"], 3, "{novelty}");
    let threshold = novelty["threshold"].as_f64().unwrap();

    let test = format!("ts:{}", bm.join("BasicMotions_TEST.ts").display());
    let truth: Vec<String> = {
        let ds = touchstone_data::load(&test).unwrap();
        ds.samples.iter().map(|s| ds.class_names[s.target.class().unwrap()].clone()).collect()
    };
    let lines = |extra: &[&str]| -> Vec<Value> {
        let mut args = vec!["predict", "--model", m, "--input", &test];
        args.extend_from_slice(extra);
        ok(&args).lines().map(|l| serde_json::from_str(l).unwrap()).collect()
    };
    let (flagged, plain) = (lines(&[]), lines(&["--no-unknown"]));
    let names: Vec<Value> = manifest["class_names"].as_array().unwrap().clone();
    let mut scores = Vec::new();
    for (i, (f, p)) in flagged.iter().zip(&plain).enumerate() {
        let score = f["novelty"].as_f64().unwrap();
        // The rule, exactly: above the threshold the class is `unknown`; --no-unknown changes
        // nothing but that.
        assert_eq!(f["novelty"], p["novelty"], "sample {i}");
        assert_eq!(f["probabilities"], p["probabilities"], "sample {i}");
        assert_eq!(f["class"] == "unknown", score > threshold, "sample {i}: novelty {score} against {threshold}");
        assert!(names.contains(&p["class"]), "sample {i}: --no-unknown gave {}", p["class"]);
        if f["class"] != "unknown" {
            assert_eq!(f["class"], p["class"], "sample {i}");
        }
        scores.push(score);
    }
    let unseen: Vec<bool> = truth.iter().map(|t| t == "Badminton").collect();
    let rate = |want: bool| {
        let of: Vec<&Value> = flagged.iter().zip(&unseen).filter(|(_, &u)| u == want).map(|(l, _)| l).collect();
        of.iter().filter(|l| l["class"] == "unknown").count() as f64 / of.len() as f64
    };
    let (caught, false_alarms, area) = (rate(true), rate(false), auroc(&scores, &unseen));
    eprintln!("unseen activity called unknown: {caught:.2}; known activities called unknown: {false_alarms:.2}; AUROC {area:.3}");
    assert!(area >= 0.8, "the novelty score hardly tells the unseen activity apart: AUROC {area:.3}");
    assert!(caught >= 0.5, "only {caught:.2} of the unseen activity's samples were called unknown");
    assert!(false_alarms <= 0.3, "{false_alarms:.2} of the known activities' samples were called unknown");
}

#[test]
fn a_folder_without_a_threshold_predicts_known_classes_and_a_bad_one_is_refused_by_field() {
    let dir = tempfile::tempdir().unwrap();
    let data = write(dir.path(), "tiny.ts", &tiny_ts(2, 20));
    let spec = format!("ts:{data}");
    let model = dir.path().join("m");
    let m = model.to_str().unwrap();
    ok(&["train", "--data", &spec, "--model", "haptr-light", "--epochs", "2", "--latency-calls", "1", "--out", m]);
    let path = model.join("model.json");
    let mut manifest = json(&path);
    assert!(manifest["novelty"]["threshold"].as_f64().unwrap().is_finite());
    // Written before thresholds existed: every prediction a known class, the score still given.
    manifest.as_object_mut().unwrap().remove("novelty");
    std::fs::write(&path, manifest.to_string()).unwrap();
    for line in ok(&["predict", "--model", m, "--input", &spec]).lines() {
        let p: Value = serde_json::from_str(line).unwrap();
        assert!(p["class"] == "a" || p["class"] == "b", "{p}");
        assert!(p["novelty"].as_f64().unwrap().is_finite());
    }
    manifest["novelty"] = serde_json::json!({"score": "mahalanobis", "threshold": 1.0, "false_alarm_rate": 0.05, "calibration_samples": 4});
    std::fs::write(&path, manifest.to_string()).unwrap();
    assert!(fails(&["predict", "--model", m, "--input", &spec]).contains("novelty.score"));
    manifest["novelty"] = serde_json::json!({"score": "energy", "threshold": 1.0, "false_alarm_rate": 1.5, "calibration_samples": 4});
    std::fs::write(&path, manifest.to_string()).unwrap();
    assert!(fails(&["predict", "--model", m, "--input", &spec]).contains("false_alarm_rate"));
}
