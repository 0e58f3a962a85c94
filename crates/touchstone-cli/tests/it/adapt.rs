//! Adapt on the robot (issue 35): `train` keeps an exemplar memory in the model folder, and
//! `touchstone adapt` teaches the model a class it never saw — its head grows — replaying that
//! memory so the known classes are kept; the adapted folder is a model like any other.

use crate::common::*;

/// Accuracy of `predict`'s JSON lines (`class_index` into `names`) against `truth`, over the
/// samples `pick` selects.
fn accuracy(lines: &[Value], names: &[Value], truth: &[String], pick: impl Fn(&str) -> bool) -> f64 {
    let hits: Vec<bool> =
        lines.iter().zip(truth).filter(|(_, t)| pick(t)).map(|(l, t)| names[l["class_index"].as_u64().unwrap() as usize] == t.as_str()).collect();
    hits.iter().filter(|&&h| h).count() as f64 / hits.len() as f64
}

#[test]
fn a_new_activity_is_learnt_from_ten_recordings_without_forgetting_the_known_ones() {
    let Some(d) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let bm = d.join("BasicMotions");
    let three = write(dir.path(), "three.ts", &only_classes(&bm.join("BasicMotions_TRAIN.ts"), &["Standing", "Running", "Walking"]));
    let badminton = write(dir.path(), "badminton.ts", &only_classes(&bm.join("BasicMotions_TRAIN.ts"), &["Badminton"]));
    let (base, adapted) = (dir.path().join("base"), dir.path().join("adapted"));
    let (b, a) = (base.to_str().unwrap(), adapted.to_str().unwrap());
    ok(&["train", "--data", &format!("ts:{three}"), "--model", "haptr-light", "--seed", "3", "--latency-calls", "1", "--out", b]);

    // The memory: every class's training-side windows (24 series, 3 of them validation), at
    // most 32 a class, described and checksummed in model.json.
    let manifest = json(&base.join("model.json"));
    let memory = &manifest["exemplars"];
    let per_class: Vec<u64> = memory["class_windows"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
    assert_eq!(per_class.len(), 3, "{memory}");
    assert!(per_class.iter().all(|&n| (5..=8).contains(&n)), "{memory}");
    assert_eq!(memory["windows"].as_u64().unwrap(), per_class.iter().sum::<u64>());
    assert_eq!(memory["bytes"].as_u64().unwrap(), std::fs::metadata(base.join("exemplars.safetensors")).unwrap().len());

    let adapt = |out: &str| {
        ok(&["adapt", "--model", b, "--data", &format!("ts:{badminton}"), "--out", out, "--holdout", "0", "--val-fraction", "0", "--seed", "5"])
    };
    adapt(a);
    let after = json(&adapted.join("model.json"));
    let names: Vec<Value> = after["class_names"].as_array().unwrap().clone();
    let mut want = manifest["class_names"].as_array().unwrap().clone();
    want.push("Badminton".into());
    assert_eq!(names, want, "the known classes keep their outputs, the new one is appended");
    let record = &after["adaptations"][0];
    assert_eq!(record["classes_added"], serde_json::json!(["Badminton"]));
    assert_eq!((record["adapt_windows"].as_u64(), record["replayed_windows"].as_u64()), (Some(10), memory["windows"].as_u64()));
    // HAPTR trains on the fast engine, which applies the default distillation on the replay.
    assert_eq!(record["distill"], 1.0, "{record}");
    // The adapted memory keeps the base's windows and adds the new class's.
    assert_eq!(after["exemplars"]["class_windows"][3], 10);
    assert_eq!(after["exemplars"]["windows"].as_u64().unwrap(), memory["windows"].as_u64().unwrap() + 10);

    // The report's base-data figures are the base's own test split, reproduced from its spec.
    let report = json(&adapted.join("report.json"));
    let base_report = json(&base.join("report.json"));
    assert_eq!(report["base_data"]["accuracy_before"], base_report["accuracy"], "{report}");
    assert!(report["new_data"].is_null(), "--holdout 0 leaves nothing of the new data to test on");

    // Unseen test series: Badminton is learnt, the known activities are kept.
    let test = format!("ts:{}", bm.join("BasicMotions_TEST.ts").display());
    let truth: Vec<String> = {
        let ds = touchstone_data::load(&test).unwrap();
        ds.samples.iter().map(|s| ds.class_names[s.target.class().unwrap()].clone()).collect()
    };
    let predict =
        |m: &str| -> Vec<Value> { ok(&["predict", "--model", m, "--input", &test]).lines().map(|l| serde_json::from_str(l).unwrap()).collect() };
    let (before_lines, after_lines) = (predict(b), predict(a));
    let old_names: Vec<Value> = manifest["class_names"].as_array().unwrap().clone();
    let old_before = accuracy(&before_lines, &old_names, &truth, |t| t != "Badminton");
    let old_after = accuracy(&after_lines, &names, &truth, |t| t != "Badminton");
    let new_after = accuracy(&after_lines, &names, &truth, |t| t == "Badminton");
    eprintln!("known activities {old_before:.3} -> {old_after:.3}; Badminton {new_after:.3}");
    assert!(new_after >= 0.8, "Badminton after adaptation: {new_after:.3}");
    assert!(old_after >= old_before - 0.1, "the known activities were forgotten: {old_before:.3} -> {old_after:.3}");

    // The same seed gives the same model, byte for byte.
    let again = dir.path().join("again");
    adapt(again.to_str().unwrap());
    for f in ["model.bpk", "exemplars.safetensors"] {
        assert_eq!(
            std::fs::read(adapted.join(f)).unwrap(),
            std::fs::read(again.join(f)).unwrap(),
            "{f} differs between two adaptations with one seed"
        );
    }
    assert_eq!(json(&again.join("model.json"))["novelty"], after["novelty"]);
}

#[test]
fn adapt_refuses_what_it_cannot_learn_from_in_one_line_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let data = write(dir.path(), "tiny.ts", &tiny_ts(2, 20));
    let spec = format!("ts:{data}");
    let base = dir.path().join("m");
    let m = base.to_str().unwrap();
    train_light(&spec, m, &[]);
    let out = dir.path().join("out");
    let o = out.to_str().unwrap();
    let adapt = |data: &str, model: &str, out: &str| fails(&["adapt", "--model", model, "--data", data, "--out", out, "--epochs", "1"]);

    // A class named what predict calls novel windows.
    let renamed =
        write(dir.path(), "unknown.ts", &std::fs::read_to_string(&data).unwrap().replace(":b\n", ":unknown\n").replace(" a b\n", " a unknown\n"));
    let e = adapt(&format!("ts:{renamed}"), m, o);
    assert!(e.contains("class `unknown`"), "{e}");
    // Other channels.
    let wide = write(dir.path(), "wide.ts", &tiny_ts(3, 10));
    let e = adapt(&format!("ts:{wide}"), m, o);
    assert!(e.contains("channels"), "{e}");
    // Its own folder as the output.
    assert!(adapt(&spec, m, m).contains("the base model's own folder"));
    // A damaged memory is refused on load, naming the file.
    let memory = base.join("exemplars.safetensors");
    let bytes = std::fs::read(&memory).unwrap();
    let mut flipped = bytes.clone();
    let last = flipped.len() - 1;
    flipped[last] ^= 1;
    std::fs::write(&memory, &flipped).unwrap();
    let e = adapt(&spec, m, o);
    assert!(e.contains("exemplars.safetensors") && e.contains("checksum"), "{e}");
    // Without the file the folder still predicts (a robot needs only model.json and model.bpk),
    // and adapt says what is missing.
    std::fs::remove_file(&memory).unwrap();
    assert!(ok(&["predict", "--model", m, "--input", &spec]).lines().count() == 20);
    let e = adapt(&spec, m, o);
    assert!(e.contains("no exemplar memory") && e.contains("lacks the file"), "{e}");
    std::fs::write(&memory, &bytes).unwrap();
    // A folder written before the memory existed: adapting it would forget its classes.
    let path = base.join("model.json");
    let mut manifest = json(&path);
    manifest.as_object_mut().unwrap().remove("exemplars");
    std::fs::write(&path, manifest.to_string()).unwrap();
    let e = adapt(&spec, m, o);
    assert!(e.contains("no exemplar memory"), "{e}");
    assert!(!out.join("model.json").exists(), "a refused adaptation wrote a model");
    // Trained with --exemplars 0: no memory file, and adapt says why.
    let bare = dir.path().join("bare");
    train_light(&spec, bare.to_str().unwrap(), &["--exemplars", "0"]);
    assert!(!bare.join("exemplars.safetensors").exists() && json(&bare.join("model.json"))["exemplars"].is_null());
    let e = adapt(&spec, bare.to_str().unwrap(), o);
    assert!(e.contains("--exemplars 0"), "{e}");
    // `train` refuses the class name too, before training.
    let e = fails(&["train", "--data", &format!("ts:{renamed}"), "--model", "haptr-light", "--epochs", "1", "--out", o]);
    assert!(e.contains("class `unknown`"), "{e}");
}
