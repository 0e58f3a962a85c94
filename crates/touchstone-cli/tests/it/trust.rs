//! Inputs that used to panic, abort or kill a run (issue 18's first cases): each now gets a
//! one-line error, or works.

use crate::common::*;
use std::io::Write;
use std::process::Stdio;

#[test]
fn a_test_class_with_no_training_samples_is_refused_before_training() {
    let Some(d) = shared() else { return };
    // bigs2's default split=files tests on objects the training files never show.
    let spec = format!("bigs2:{}?label=object", d.join("bigs_v2").display());
    let out = tempfile::tempdir().unwrap();
    let e = fails(&["train", "--data", &spec, "--model", "haptr-light", "--out", out.path().to_str().unwrap()]);
    assert!(e.contains("no training samples"), "{e}");
    assert!(!out.path().join("model.bpk").exists(), "refused before any training");
}

#[test]
fn a_declared_class_without_samples_trains_instead_of_panicking() {
    let dir = tempfile::tempdir().unwrap();
    // Classes a, b and an unused c: c gets no samples anywhere.
    let ts = tiny_ts(2, 24).replace("@classLabel true a b", "@classLabel true a b c");
    let data = format!("ts:{}", write(dir.path(), "abc.ts", &ts));
    let out = dir.path().join("m");
    ok(&["train", "--data", &data, "--model", "haptr-light", "--epochs", "2", "--latency-calls", "10", "--out", out.to_str().unwrap()]);
    let r = json(&out.join("report.json"));
    assert!(r["accuracy"].as_f64().unwrap() <= 1.0);
}

fn vulpi_tree(dir: &Path) {
    let mut imu = String::from("time,wx,wy,wz,ax,ay,az\n");
    for i in 0..600 {
        imu += &format!("{},0.1,0.2,0.3,0.4,0.5,9.8\n", i as f32 * 0.02);
    }
    let mut pro = String::from("time,velL,velR,curL,curR\n");
    for i in 0..200 {
        pro += &format!("{},{},1,2,3\n", i as f32 * 0.0625, i);
    }
    for class in ["A", "B"] {
        std::fs::create_dir_all(dir.join(class)).unwrap();
        write(dir, &format!("{class}/imu_1.csv"), &imu);
        write(dir, &format!("{class}/pro_1.csv"), &pro);
    }
}

#[test]
fn vulpi_windows_that_round_to_nothing_or_strides_past_infinity_are_clear() {
    let dir = tempfile::tempdir().unwrap();
    vulpi_tree(dir.path());
    let root = dir.path().display().to_string();
    let e = fails(&["inspect", &format!("vulpi:{root}?partition=0.001&window=0.001")]);
    assert!(e.contains("at least 2"), "{e}");
    let e = fails(&["inspect", &format!("vulpi:{root}?stride=inf")]);
    assert!(e.contains("finite"), "{e}");
    // A stride beyond the partition: one window per partition (three partitions of 12 s).
    let t = ok(&["inspect", &format!("vulpi:{root}?stride=1e30")]);
    assert!(t.contains("samples     6"), "{t}");
}

#[test]
fn bench_refuses_counts_that_crashed_it() {
    for (args, want) in [
        (vec!["--model", "haptr-light", "--shape", "160x6", "--train-batch", "0"], "--train-batch 0"),
        (vec!["--model", "haptr-light", "--shape", "160x6", "--classes", "0"], "--classes 0"),
        (vec!["--model", "knn-dtw", "--shape", "16x2", "--train", "1", "--classes", "2"], "--train 1"),
        (vec!["--model", "haptr-light", "--shape", "100000x100000"], "at most 4096 steps"),
        (vec!["--model", "haptr-light", "--shape", "160x6", "--calls", "0"], "--calls 0"),
    ] {
        let e = fails(&[&["bench"], args.as_slice()].concat());
        assert!(e.contains(want), "{e}");
    }
    let o = bin().args(["--threads", "100000", "inspect", "ts:x"]).output().unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--threads 100000"));
}

#[test]
fn a_closed_stderr_does_not_kill_training() {
    let dir = tempfile::tempdir().unwrap();
    let data = format!("ts:{}", write(dir.path(), "t.ts", &tiny_ts(2, 24)));
    let out = dir.path().join("m");
    let mut child = bin()
        .args(["train", "--data", &data, "--model", "haptr-light", "--epochs", "3", "--latency-calls", "10", "--out", out.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stderr.take()); // the reader goes away, as `| head -2` does
    let status = child.wait().unwrap();
    assert!(status.success(), "{status:?}");
    assert!(out.join("report.json").exists());
}

/// A small trained HAPTR2 model (two modalities) to corrupt.
fn trained_model(dir: &Path) -> (String, String) {
    let data = format!("ts:{}?modalities=a:0-0,b:1-1", write(dir, "t.ts", &tiny_ts(2, 24)));
    let out = dir.join("m");
    ok(&["train", "--data", &data, "--model", "haptr2-light", "--epochs", "2", "--latency-calls", "10", "--out", out.to_str().unwrap()]);
    (out.display().to_string(), data)
}

#[test]
fn a_corrupt_model_json_or_weights_file_is_refused_on_load() {
    let dir = tempfile::tempdir().unwrap();
    let (model, data) = trained_model(dir.path());
    let manifest_path = Path::new(&model).join("model.json");
    let good = std::fs::read_to_string(&manifest_path).unwrap();
    let edits: Vec<(&str, Box<dyn Fn(&mut Value)>)> = vec![
        ("modalities", Box::new(|m| m["config"]["modalities"][1][0] = 99.into())),
        ("n_heads", Box::new(|m| m["config"]["n_heads"] = 0.into())),
        ("n_heads", Box::new(|m| m["config"]["n_heads"] = 3.into())),
        ("seq_len", Box::new(|m| m["config"]["seq_len"] = 0.into())),
        ("dropout", Box::new(|m| m["config"]["dropout"] = 2.0.into())),
        ("class_names", Box::new(|m| m["class_names"] = serde_json::json!([]))),
        ("channel_names", Box::new(|m| m["channel_names"] = serde_json::json!(["x"]))),
        ("std[0]", Box::new(|m| m["standardizer"]["std"][0] = 0.0.into())),
        ("std[1]", Box::new(|m| m["standardizer"]["std"][1] = (-1.0).into())),
        ("mean[0]", Box::new(|m| m["standardizer"]["mean"][0] = 1e39.into())),
    ];
    for (field, edit) in edits {
        let mut m: Value = serde_json::from_str(&good).unwrap();
        edit(&mut m);
        std::fs::write(&manifest_path, m.to_string()).unwrap();
        for cmd in [&["eval", "--model", &model, "--data", &data, "--split", "all"][..], &["bench", "--model", &model][..]] {
            let e = fails(cmd);
            assert!(e.contains("model.json") && e.contains(field), "{field}: {e}");
        }
    }
    std::fs::write(&manifest_path, &good).unwrap();
    ok(&["eval", "--model", &model, "--data", &data, "--split", "all"]);
    // One flipped byte in the tensor data: refused, not silently served.
    let weights = Path::new(&model).join("model.bpk");
    let mut bytes = std::fs::read(&weights).unwrap();
    let at = bytes.len() - 17;
    bytes[at] ^= 0x40;
    std::fs::write(&weights, &bytes).unwrap();
    let e = fails(&["eval", "--model", &model, "--data", &data, "--split", "all"]);
    assert!(e.contains("model.bpk") && e.contains("checksum"), "{e}");
}

/// Checkpoint writing steps per epoch (`crash_point` calls in `touchstone_models::train`).
const STEPS_PER_CHECKPOINT: usize = 7;

#[test]
fn a_training_killed_at_any_checkpoint_step_resumes_to_the_uninterrupted_model() {
    let dir = tempfile::tempdir().unwrap();
    let data = format!("ts:{}", write(dir.path(), "t.ts", &tiny_ts(2, 32)));
    let epochs = 3;
    let train = |out: &Path, abort_at: Option<usize>| {
        let mut c = bin();
        c.args(["train", "--data", &data, "--model", "haptr-light", "--epochs", &epochs.to_string(), "--seed", "7"]);
        c.args(["--latency-calls", "10", "--out", out.to_str().unwrap()]);
        if let Some(k) = abort_at {
            c.env("TOUCHSTONE_ABORT_AT_CHECKPOINT_STEP", k.to_string());
        }
        c.output().unwrap()
    };
    // The model's outputs on every sample, written with full f32 precision: equal outputs of
    // equal architectures are equal weights. (model.bpk's bytes also hold burn's random
    // parameter ids, which differ between any two processes.)
    let outputs = |model: &Path| ok(&["predict", "--model", model.to_str().unwrap(), "--input", &data]);
    let whole = dir.path().join("whole");
    assert!(train(&whole, None).status.success());
    let want = outputs(&whole);
    let want_accuracy = json(&whole.join("report.json"))["accuracy"].clone();
    for k in 1..=epochs * STEPS_PER_CHECKPOINT {
        let out = dir.path().join(format!("killed-{k}"));
        let killed = train(&out, Some(k));
        assert!(!killed.status.success(), "step {k}: the run should have been killed");
        assert!(!out.join("model.bpk").exists(), "step {k}: killed before the model was written");
        let resumed = train(&out, None);
        assert!(resumed.status.success(), "step {k}: {}", String::from_utf8_lossy(&resumed.stderr));
        assert_eq!(outputs(&out), want, "step {k}: the resumed model differs from the uninterrupted one");
        assert_eq!(json(&out.join("report.json"))["accuracy"], want_accuracy, "step {k}");
        let left: Vec<String> =
            std::fs::read_dir(out.join("checkpoint")).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        assert_eq!(left, vec![format!("gen-{epochs:06}")], "step {k}: one committed generation, no temporary folders");
    }
}

#[test]
fn a_model_folder_killed_while_committing_holds_the_old_model_or_the_new_one_never_a_mix() {
    let dir = tempfile::tempdir().unwrap();
    let data = format!("ts:{}", write(dir.path(), "t.ts", &tiny_ts(2, 24)));
    let train = |out: &Path, seed: &str, abort_at: Option<usize>| {
        let mut c = bin();
        c.args(["train", "--data", &data, "--model", "haptr-light", "--epochs", "2", "--seed", seed, "--latency-calls", "10"]);
        c.args(["--no-resume", "--out", out.to_str().unwrap()]);
        if let Some(k) = abort_at {
            c.env("TOUCHSTONE_ABORT_AT_COMMIT_STEP", k.to_string());
        }
        c.output().unwrap()
    };
    let old = dir.path().join("old");
    assert!(train(&old, "1", None).status.success());
    let files = ["model.json", "model.bpk", "report.json", "report.md"];
    let read = |d: &Path| files.iter().map(|f| std::fs::read(d.join(f)).unwrap()).collect::<Vec<_>>();
    let old_files = read(&old);
    let mut k = 1;
    loop {
        let out = dir.path().join(format!("killed-{k}"));
        std::fs::create_dir_all(&out).unwrap();
        for f in std::fs::read_dir(&old).unwrap() {
            let f = f.unwrap();
            if f.file_type().unwrap().is_file() {
                std::fs::copy(f.path(), out.join(f.file_name())).unwrap();
            }
        }
        let run = train(&out, "2", Some(k));
        if run.status.success() {
            break;
        }
        // A reader first (it completes a committed write), then the folder as it is left.
        ok(&["predict", "--model", out.to_str().unwrap(), "--input", &data]);
        let now = read(&out);
        if k == 1 {
            assert_eq!(now, old_files, "killed before the commit point: the old model and report, whole");
        } else {
            // (report.md and the pictures may well be equal: two seeds can score alike.)
            for (f, (a, b)) in files.iter().zip(now.iter().zip(&old_files)).take(3) {
                assert_ne!(a, b, "step {k}: {f} is still the old one beside the new model");
            }
            let (manifest, report) = (json(&out.join("model.json")), json(&out.join("report.json")));
            assert_eq!(manifest["train_s"], report["training"]["train_s"], "step {k}: the report is not this model's");
        }
        let names: Vec<String> = std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        // An uncommitted stage may stay (readers ignore it, the next writer removes it); a
        // committed one is always finished by the reader.
        assert!(!names.iter().any(|n| n == ".commit.ready"), "step {k}: a committed stage is left: {names:?}");
        k += 1;
        assert!(k < 40, "the commit should finish within 40 steps");
    }
    assert!(k > 3, "the commit has a crash point before and after its commit point and per file");
}

#[test]
fn temporary_files_and_stages_a_killed_run_left_are_removed_by_the_next_writer() {
    let dir = tempfile::tempdir().unwrap();
    let data = format!("ts:{}", write(dir.path(), "t.ts", &tiny_ts(2, 24)));
    let out = dir.path().join("m");
    write(&out, ".report.json.4000001.tmp", "half a report");
    write(&out.join("fold-1"), ".model.json.4000002.tmp", "half a manifest");
    write(&out.join(".commit.writing"), "model.bpk", "half the weights");
    write(&out, "notes.tmp", "mine");
    ok(&["train", "--data", &data, "--model", "haptr-light", "--epochs", "1", "--latency-calls", "10", "--out", out.to_str().unwrap()]);
    assert!(!out.join(".report.json.4000001.tmp").exists() && !out.join("fold-1/.model.json.4000002.tmp").exists());
    assert!(!out.join(".commit.writing").exists());
    assert_eq!(std::fs::read_to_string(out.join("notes.tmp")).unwrap(), "mine");
}

#[test]
fn no_resume_removes_only_what_training_wrote() {
    let dir = tempfile::tempdir().unwrap();
    let data = format!("ts:{}", write(dir.path(), "t.ts", &tiny_ts(2, 24)));
    let out = dir.path().join("m");
    let args = ["train", "--data", &data, "--model", "haptr-light", "--epochs", "2", "--latency-calls", "10", "--out", out.to_str().unwrap()];
    ok(&args);
    write(&out.join("checkpoint"), "my-notes.txt", "mine");
    ok(&[&args[..], &["--no-resume"]].concat());
    assert_eq!(std::fs::read_to_string(out.join("checkpoint/my-notes.txt")).unwrap(), "mine");
}

#[test]
fn predict_refuses_samples_longer_than_the_window_unless_asked_to_crop() {
    let dir = tempfile::tempdir().unwrap();
    let data = format!("ts:{}", write(dir.path(), "t.ts", &tiny_ts(2, 24)));
    let out = dir.path().join("m");
    ok(&["train", "--data", &data, "--model", "haptr-light", "--epochs", "2", "--latency-calls", "10", "--out", out.to_str().unwrap()]);
    let model = out.to_str().unwrap();
    // The model reads 12 steps: a 20-row CSV sample would have been cut silently.
    let rows: String = (0..20).map(|t| format!("{}.0,{}.5\n", t % 5, t % 3)).collect();
    let long = write(dir.path(), "long.csv", &format!("dim_0,dim_1\n{rows}"));
    let e = fails(&["predict", "--model", model, "--input", &long]);
    assert!(e.contains("long.csv") && e.contains("20 time steps") && e.contains("reads 12"), "{e}");
    let o = bin().args(["predict", "--model", model, "--input", &long, "--length-mismatch", "crop"]).output().unwrap();
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("cut to their first 12"));
    let cropped: Value = serde_json::from_str(String::from_utf8_lossy(&o.stdout).lines().next().unwrap()).unwrap();
    let first12 = write(dir.path(), "first12.csv", &format!("dim_0,dim_1\n{}", rows.lines().take(12).map(|l| format!("{l}\n")).collect::<String>()));
    let exact: Value = serde_json::from_str(ok(&["predict", "--model", model, "--input", &first12]).lines().next().unwrap()).unwrap();
    assert_eq!(cropped["probabilities"], exact["probabilities"], "crop keeps the first 12 steps");
    // Shorter samples are padded, and said so.
    let short = write(dir.path(), "short.csv", "dim_0,dim_1\n1,2\n3,4\n");
    let o = bin().args(["predict", "--model", model, "--input", &short]).output().unwrap();
    assert!(o.status.success() && String::from_utf8_lossy(&o.stderr).contains("padded"));
}

#[test]
fn a_second_run_into_the_same_out_folder_is_refused_while_the_first_writes() {
    let dir = tempfile::tempdir().unwrap();
    let data = format!("ts:{}", write(dir.path(), "t.ts", &tiny_ts(2, 24)));
    let out = dir.path().join("m");
    let out_s = out.to_str().unwrap().to_string();
    let args = |epochs: &str| -> Vec<String> {
        ["train", "--data", &data, "--model", "haptr-large", "--epochs", epochs, "--latency-calls", "10", "--out", &out_s].map(String::from).to_vec()
    };
    let mut first = bin().args(args("200")).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
    // Wait until the first run holds the lock (its checkpoint folder appears after its first epoch).
    let t0 = std::time::Instant::now();
    while !out.join("checkpoint").exists() && t0.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let second = bin().args(args("2")).output().unwrap();
    first.kill().unwrap();
    first.wait().unwrap();
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success() && err.contains("another touchstone run is writing here"), "{err}");
    // A file given as --out fails before any training.
    let file = write(dir.path(), "a-file", "x");
    let e = fails(&["train", "--data", &data, "--model", "haptr-light", "--epochs", "2", "--out", &file]);
    assert!(e.contains("--out") && e.contains("a-file"), "{e}");
}

#[test]
fn zero_counts_and_a_stream_too_short_for_a_window_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let data = format!("ts:{}", write(dir.path(), "t.ts", &tiny_ts(2, 24)));
    let out = dir.path().join("m");
    let o = out.to_str().unwrap();
    let base = ["train", "--data", data.as_str(), "--model", "haptr-light", "--out", o];
    for (flag, want) in
        [("--epochs", "--epochs 0"), ("--batch-size", "--batch-size 0"), ("--patience", "--patience 0"), ("--latency-calls", "--latency-calls 0")]
    {
        let e = fails(&[&base[..], &[flag, "0"]].concat());
        assert!(e.contains(want), "{e}");
    }
    ok(&[&base[..], &["--epochs", "2", "--latency-calls", "10"]].concat());
    // The model reads 12 rows: a stream of 5 ends before any window.
    let mut child = bin()
        .args(["predict", "--model", o, "--input", "-", "--stream"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(b"1,2\n3,4\n5,6\n7,8\n9,0\n").unwrap();
    let done = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&done.stderr);
    assert!(!done.status.success() && err.contains("ended after 5 rows") && err.contains("12"), "{err}");
}

#[test]
fn samples_too_long_for_attention_are_refused_before_training() {
    let dir = tempfile::tempdir().unwrap();
    let long: Vec<String> = (0..200_000).map(|i| format!("{}", (i % 13) as f32 * 0.5)).collect();
    let case = long.join(",");
    let text = format!("@problemName long\n@classLabel true a b\n@data\n{case}:a\n{case}:b\n{case}:a\n{case}:b\n");
    let data = format!("ts:{}", write(dir.path(), "long.ts", &text));
    let out = dir.path().join("m");
    let e = fails(&["train", "--data", &data, "--model", "haptr-light", "--out", out.to_str().unwrap()]);
    assert!(e.contains("attention over 200000 × 200000 steps") && e.contains("--max-memory-gib 16"), "{e}");
    assert!(!out.join("checkpoint").exists(), "refused before the first epoch: {e}");
    let e = fails(&["train", "--data", &data, "--model", "haptr-light", "--max-memory-gib", "0", "--out", out.to_str().unwrap()]);
    assert!(e.contains("--max-memory-gib 0: expected a positive size"), "{e}");
}
