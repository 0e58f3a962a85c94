//! Unknown inputs (issue 35): a classifier's predictions carry a novelty score (the local
//! outlier factor among its exemplar memory's windows, or the energy of its logits without
//! one), its threshold is calibrated at training
//! on the validation split, and above it `predict` says `unknown` unless `--no-unknown`.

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
    train_light(&spec, m, &[]);
    let path = model.join("model.json");
    let mut manifest = json(&path);
    assert!(manifest["novelty"]["threshold"].as_f64().unwrap().is_finite());
    // `--false-alarm-rate` moves the threshold along the same scores (same seed, same weights):
    // letting half the validation windows through sets it no higher.
    let loose = dir.path().join("loose");
    train_light(&spec, loose.to_str().unwrap(), &["--false-alarm-rate", "0.5"]);
    let loose_novelty = json(&loose.join("model.json"))["novelty"].clone();
    assert_eq!(loose_novelty["false_alarm_rate"], 0.5, "{loose_novelty}");
    assert_eq!(loose_novelty["calibration_samples"], manifest["novelty"]["calibration_samples"]);
    assert!(loose_novelty["threshold"].as_f64().unwrap() <= manifest["novelty"]["threshold"].as_f64().unwrap(), "{loose_novelty}");
    for rate in ["0", "1", "1.5", "NaN"] {
        let e =
            fails(&["train", "--data", &spec, "--model", "haptr-light", "--false-alarm-rate", rate, "--out", dir.path().join("x").to_str().unwrap()]);
        assert!(e.contains("--false-alarm-rate") && e.contains("(0, 1)"), "{rate}: {e}");
    }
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

/// Symlinks `runs` of the terrain `class` (their `imu_N.csv` and `pro_N.csv`) into `dir/class`.
fn link_runs(src: &std::path::Path, dir: &std::path::Path, class: &str, runs: std::ops::RangeInclusive<usize>) {
    let to = dir.join(class);
    std::fs::create_dir_all(&to).unwrap();
    for n in runs {
        for kind in ["imu", "pro"] {
            let name = format!("{kind}_{n}.csv");
            std::os::unix::fs::symlink(src.join(class).join(&name), to.join(&name)).unwrap();
        }
    }
}

#[test]
fn a_terrain_the_network_takes_for_a_known_one_is_caught_by_the_memory() {
    // Leave ploughed ground out: a network trained on concrete, dirt road and unploughed ground
    // takes much of it for unploughed ground (its energy hardly tells it apart), while its
    // vibration spectra are unlike the windows the exemplar memory holds.
    let Some(d) = shared() else { return };
    let src = d.join("vulpi_terrain");
    let dir = tempfile::tempdir().unwrap();
    let (train, known, new) = (dir.path().join("train"), dir.path().join("known"), dir.path().join("new"));
    // Held out by whole runs: the last run of each known terrain recorded in several.
    link_runs(&src, &train, "CONCRETE", 1..=5);
    link_runs(&src, &train, "DIRT_ROAD", 1..=1);
    link_runs(&src, &train, "UNPLOUGHED", 1..=4);
    link_runs(&src, &known, "CONCRETE", 6..=6);
    link_runs(&src, &known, "UNPLOUGHED", 5..=5);
    link_runs(&src, &new, "PLOUGHED", 1..=3);
    let model = dir.path().join("m");
    let m = model.to_str().unwrap();
    let spec = |p: &std::path::Path| format!("vulpi:{}", p.display());
    ok(&[
        "train",
        "--data",
        &spec(&train),
        "--model",
        "haptr2-light",
        "--features",
        "spectrogram",
        "--seed",
        "0",
        "--latency-calls",
        "1",
        "--out",
        m,
    ]);
    let novelty = json(&model.join("model.json"))["novelty"].clone();
    assert_eq!(novelty["score"], "memory-lof", "{novelty}");
    assert!(novelty["calibration_samples"].as_u64().unwrap() >= 20, "{novelty}");
    // Validation partitions of runs the memory holds windows of are scored without them; dirt
    // road's, its class's only run, against the whole memory.
    let (held_out, calibrated) = (novelty["held_out_recording_samples"].as_u64().unwrap(), novelty["calibration_samples"].as_u64().unwrap());
    assert!(held_out > calibrated / 2 && held_out < calibrated, "{novelty}");
    let threshold = novelty["threshold"].as_f64().unwrap();
    let predict = |p: &std::path::Path| -> Vec<Value> {
        ok(&["predict", "--model", m, "--input", &spec(p)]).lines().map(|l| serde_json::from_str(l).unwrap()).collect()
    };
    let (known, new) = (predict(&known), predict(&new));
    let lines: Vec<&Value> = known.iter().chain(&new).collect();
    let is_new: Vec<bool> = known.iter().map(|_| false).chain(new.iter().map(|_| true)).collect();
    let field = |key: &str| -> Vec<f64> { lines.iter().map(|l| l[key].as_f64().unwrap_or_else(|| panic!("no `{key}` in {l}"))).collect() };
    let (score, energy, distance) = (field("novelty"), field("energy"), field("memory_distance"));
    // The score is the memory's factor, and the rule is exact.
    for (i, l) in lines.iter().enumerate() {
        assert_eq!(score[i], distance[i], "window {i}: novelty {} against its memory score {}", score[i], distance[i]);
        assert_eq!(l["class"] == "unknown", score[i] > threshold, "window {i}: novelty {} against {threshold}", score[i]);
    }
    let (by_score, by_energy) = (auroc(&score, &is_new), auroc(&energy, &is_new));
    let rate = |want: bool| {
        let of: Vec<&&Value> = lines.iter().zip(&is_new).filter(|(_, &u)| u == want).map(|(l, _)| l).collect();
        of.iter().filter(|l| l["class"] == "unknown").count() as f64 / of.len() as f64
    };
    let (caught, false_alarms) = (rate(true), rate(false));
    eprintln!("AUROC: novelty {by_score:.3}, the energy {by_energy:.3}; unknown: new {caught:.2}, known {false_alarms:.2}");
    // Measured: novelty 0.908, the energy 0.632; 0.87 of the new windows unknown, 0.23 of the
    // known terrains' held-out runs (0.92 and 0.34 with the threshold set on partitions scored
    // against their own runs' windows).
    assert!(by_score >= 0.85, "the novelty score hardly tells ploughed ground apart: AUROC {by_score:.3}");
    assert!(by_score >= by_energy + 0.15, "the memory adds little: AUROC {by_score:.3} against the energy's {by_energy:.3}");
    assert!(caught >= 0.8, "only {caught:.2} of the ploughed windows were called unknown");
    // The threshold was calibrated on partitions of the training runs, each scored as a new run:
    // other runs of the known terrains (another day, other ground) still raise more false alarms
    // than the 5 % it was set to, but far from most.
    assert!(false_alarms <= 0.3, "{false_alarms:.2} of the known terrains' held-out runs were called unknown");
    // `bench` says what the memory's score adds to a prediction, over the whole memory.
    let bench = dir.path().join("bench.json");
    ok(&["bench", "--model", m, "--calls", "20", "--json", bench.to_str().unwrap()]);
    let b = json(&bench);
    // The score scans the first 128 windows of each class (`SCORED_PER_CLASS`), the replay all of them.
    let class_windows = json(&model.join("model.json"))["exemplars"]["class_windows"].clone();
    let scanned: u64 = class_windows.as_array().unwrap().iter().map(|n| n.as_u64().unwrap().min(128)).sum();
    assert!(class_windows.as_array().unwrap().iter().any(|n| n.as_u64().unwrap() > 128), "{class_windows}");
    assert_eq!(b["memory_windows"], scanned, "{b}");
    let us = b["memory_distance_us"].as_f64().unwrap();
    assert!(us.is_finite() && us > 0.0, "memory score {us} µs");
    assert_eq!(b["memory_bytes"], json(&model.join("model.json"))["exemplars"]["bytes"], "{b}");
    streamed_novelty_is_smoothed_over_the_calibrated_span(m, &spec(&dir.path().join("known")), &spec(&dir.path().join("new")), &novelty);
    recorded_runs_are_smoothed_as_a_stream_of_them_when_asked(m, &spec(&dir.path().join("known")), &spec(&dir.path().join("new")), threshold);
    the_adaptation_report_says_how_well_the_base_flagged_the_new_terrain(
        m,
        &spec(&dir.path().join("known")),
        &spec(&dir.path().join("new")),
        &dir.path().join("adapted"),
    );
    // A folder calibrated before the factor (`energy+memory`, the standardisation of a sum the
    // code no longer computes) loads and is judged on the energy alone, against its energy-only
    // threshold: never the factor against a threshold set for another score.
    let path = model.join("model.json");
    let mut manifest = json(&path);
    let energy_threshold = manifest["novelty"]["memory"]["energy_threshold"].as_f64().unwrap();
    manifest["novelty"]["score"] = "energy+memory".into();
    manifest["novelty"]["memory"] = serde_json::json!({"neighbours": 3, "energy_mean": -5.0, "energy_std": 1.0, "distance_mean": 20.0,
        "distance_std": 4.0, "energy_threshold": energy_threshold});
    std::fs::write(&path, manifest.to_string()).unwrap();
    for l in predict(&dir.path().join("new")).iter().chain(&predict(&dir.path().join("known"))) {
        let (score, energy) = (l["novelty"].as_f64().unwrap(), l["energy"].as_f64().unwrap());
        assert_eq!(score, energy, "{l}");
        assert!(l.get("memory_distance").is_none(), "{l}");
        assert_eq!(l["class"] == "unknown", energy > energy_threshold, "{l}");
    }
}

/// The rows of a stream rebuilt from a dataset's windows, and the windows' stride: each run of
/// windows one stride apart (a 5 s partition's, in order) gives its first window's rows, then
/// each next window's new ones; the partitions follow one another.
fn stream_rows(spec: &str) -> (String, usize) {
    let ds = touchstone_data::load(spec).unwrap();
    let c = ds.n_channels();
    let (mut text, mut stride) = (String::new(), None);
    let mut push = |rows: &[f32]| {
        for row in rows.chunks(c) {
            text += &row.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(",");
            text.push('\n');
        }
    };
    for (i, s) in ds.samples.iter().enumerate() {
        let same_run = i > 0 && ds.samples[i - 1].group == s.group;
        if !same_run {
            push(&s.signal.data);
            continue;
        }
        let prev = &ds.samples[i - 1].signal.data;
        let t = prev.len() / c;
        let shift = (1..t).find(|&k| prev[k * c..] == s.signal.data[..(t - k) * c]).expect("consecutive windows of a partition overlap");
        let first = *stride.get_or_insert(shift);
        assert_eq!(first, shift, "windows {first} apart, then {shift}");
        push(&s.signal.data[(t - shift) * c..]);
    }
    (text, stride.unwrap())
}

/// `predict --stream` over `rows` (CSV lines), one JSON line per classified window.
fn stream(model: &str, rows: &str, extra: &[&str]) -> Vec<Value> {
    use std::io::Write;
    let mut child = bin()
        .args(["predict", "--model", model, "--input", "-", "--stream"])
        .args(extra)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let rows = rows.to_string();
    let writer = std::thread::spawn(move || stdin.write_all(rows.as_bytes()).unwrap());
    let out = child.wait_with_output().unwrap();
    writer.join().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

/// A stream judges the memory's factor averaged (geometric mean) over the last 10 windows of
/// the training stride, against the model's threshold: the same rule on a steadier score, so the
/// unseen terrain is told apart better than window by window, without more false alarms on the
/// known terrains' other runs.
fn streamed_novelty_is_smoothed_over_the_calibrated_span(model: &str, known: &str, new: &str, novelty: &Value) {
    let calibration = &novelty["stream"];
    let spans: Vec<u64> = calibration["spans"].as_array().unwrap().iter().map(|s| s["windows"].as_u64().unwrap()).collect();
    assert_eq!(spans, [5, 10, 20], "{calibration}");
    let ((known_rows, stride), (new_rows, _)) = (stream_rows(known), stream_rows(new));
    assert_eq!(calibration["stride_steps"].as_u64().unwrap() as usize, stride, "the calibration found the data's stride: {calibration}");
    // Validation runs: smoothing lowers the share above the threshold (5 % window by window).
    for span in calibration["spans"].as_array().unwrap() {
        assert!(span["false_alarm_rate"].as_f64().unwrap() <= novelty["false_alarm_rate"].as_f64().unwrap(), "{span}");
    }
    let threshold = novelty["threshold"].as_f64().unwrap();
    let s = stride.to_string();
    let (known, new) = (stream(model, &known_rows, &["--stride", &s]), stream(model, &new_rows, &["--stride", &s]));
    let rule = |lines: &[Value]| {
        let factors: Vec<f64> = lines.iter().map(|l| l["memory_distance"].as_f64().unwrap()).collect();
        for (i, l) in lines.iter().enumerate() {
            // What the stream has held, up to ten strides.
            let n = l["novelty_windows"].as_u64().unwrap() as usize;
            assert_eq!(n, (i + 1).min(10), "line {i}: {l}");
            let (score, mean) = (l["novelty"].as_f64().unwrap(), factors[i + 1 - n..=i].iter().map(|f| f.ln()).sum::<f64>() / n as f64);
            assert!((score - mean.exp()).abs() <= 1e-5 * score, "line {i}: {score} against the geometric mean {}", mean.exp());
            assert_eq!(l["class"] == "unknown", score > threshold, "line {i}: {l}");
        }
    };
    rule(&known);
    rule(&new);
    let lines: Vec<&Value> = known.iter().chain(&new).collect();
    let is_new: Vec<bool> = known.iter().map(|_| false).chain(new.iter().map(|_| true)).collect();
    let field = |key: &str| -> Vec<f64> { lines.iter().map(|l| l[key].as_f64().unwrap()).collect() };
    let (smoothed, alone) = (auroc(&field("novelty"), &is_new), auroc(&field("memory_distance"), &is_new));
    let unknown = |of: &[Value], key: &str| of.iter().filter(|l| l[key].as_f64().unwrap() > threshold).count() as f64 / of.len() as f64;
    let (caught, false_alarms) = (unknown(&new, "novelty"), unknown(&known, "novelty"));
    let (caught_alone, false_alarms_alone) = (unknown(&new, "memory_distance"), unknown(&known, "memory_distance"));
    eprintln!(
        "stream AUROC: smoothed {smoothed:.3}, each window alone {alone:.3}; unknown: new {caught:.3} ({caught_alone:.3} alone), known {false_alarms:.3} ({false_alarms_alone:.3} alone)"
    );
    // Measured: AUROC 0.913 against 0.890; new 0.902 (0.867), known 0.251 (0.252).
    assert!(smoothed >= alone + 0.01, "smoothing adds little: AUROC {smoothed:.3} against {alone:.3} window by window");
    assert!(
        caught > caught_alone && false_alarms <= false_alarms_alone + 0.01,
        "smoothed: {caught:.3} / {false_alarms:.3}, alone {caught_alone:.3} / {false_alarms_alone:.3}"
    );
    // `--novelty-window 1` is the window's own score; a span past the limit is refused by name.
    let alone_lines = stream(model, &new_rows, &["--stride", &s, "--novelty-window", "1"]);
    assert!(alone_lines.iter().all(|l| l["novelty"] == l["memory_distance"] && l["novelty_windows"] == 1));
    let err = fails(&["predict", "--model", model, "--input", "-", "--stream", "--novelty-window", "601"]);
    assert!(err.contains("--novelty-window") && err.contains("to 600"), "{err}");
}

/// Offline, `--novelty-window N` judges a data spec's windows as a stream of each recording
/// would: within a partition (consecutive windows one stride apart), the geometric mean of the
/// last N factors, starting afresh at each partition.
fn recorded_runs_are_smoothed_as_a_stream_of_them_when_asked(model: &str, known: &str, new: &str, threshold: f64) {
    let judged = |spec: &str| -> Vec<Value> {
        let lines: Vec<Value> =
            ok(&["predict", "--model", model, "--input", spec, "--novelty-window", "10"]).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        let groups: Vec<Option<String>> = touchstone_data::load(spec).unwrap().samples.into_iter().map(|s| s.group).collect();
        assert_eq!(lines.len(), groups.len());
        let mut held = 0;
        for (i, l) in lines.iter().enumerate() {
            held = if i > 0 && groups[i - 1] == groups[i] { held + 1 } else { 1 };
            let n = held.min(10);
            assert_eq!(l["novelty_windows"].as_u64().unwrap() as usize, n, "sample {i}: {l}");
            let mean = lines[i + 1 - n..=i].iter().map(|l| l["memory_distance"].as_f64().unwrap().ln()).sum::<f64>() / n as f64;
            let score = l["novelty"].as_f64().unwrap();
            assert!((score - mean.exp()).abs() <= 1e-5 * score, "sample {i}: {score} against the geometric mean {}", mean.exp());
            assert_eq!(l["class"] == "unknown", score > threshold, "sample {i}: {l}");
        }
        lines
    };
    let (known, new) = (judged(known), judged(new));
    let lines: Vec<&Value> = known.iter().chain(&new).collect();
    let is_new: Vec<bool> = known.iter().map(|_| false).chain(new.iter().map(|_| true)).collect();
    let field = |key: &str| -> Vec<f64> { lines.iter().map(|l| l[key].as_f64().unwrap()).collect() };
    let (smoothed, alone) = (auroc(&field("novelty"), &is_new), auroc(&field("memory_distance"), &is_new));
    eprintln!("offline, smoothed per recording: AUROC {smoothed:.3} against {alone:.3} window by window");
    assert!(smoothed >= alone + 0.01, "smoothing adds little offline: AUROC {smoothed:.3} against {alone:.3}");
}

/// `adapt` on the unseen terrain reports the base's novelty AUROC on the new data's held-out
/// recordings, window by window and as a stream of each recording would judge it, and
/// recalibrates the threshold with the new terrain's validation partitions and the known
/// terrains' memory windows, each scored as a new run.
fn the_adaptation_report_says_how_well_the_base_flagged_the_new_terrain(model: &str, known: &str, new: &str, out: &std::path::Path) {
    ok(&["adapt", "--model", model, "--data", new, "--out", out.to_str().unwrap(), "--seed", "0"]);
    let report = json(&out.join("report.json"));
    let (alone, stream) = (report["novelty_auroc"].as_f64().unwrap(), report["novelty_auroc_stream"].as_f64().unwrap());
    eprintln!("adapt report: novelty AUROC {alone:.3}, as a stream {stream:.3}");
    assert!(alone >= 0.85 && stream > alone, "novelty AUROC {alone:.3}, as a stream {stream:.3}: {report}");
    assert!(std::fs::read_to_string(out.join("report.md")).unwrap().contains("as a stream of it would be"));
    let novelty = json(&out.join("model.json"))["novelty"].clone();
    let unknown = |m: &std::path::Path| {
        let lines = ok(&["predict", "--model", m.to_str().unwrap(), "--input", known]);
        lines.lines().filter(|l| serde_json::from_str::<Value>(l).unwrap()["class"] == "unknown").count() as f64 / lines.lines().count() as f64
    };
    let (before, after) = (unknown(std::path::Path::new(model)), unknown(out));
    eprintln!("known terrains' other runs called unknown: {before:.3} by the base, {after:.3} adapted (threshold {})", novelty["threshold"]);
    let count = |key: &str| novelty[key].as_u64().unwrap_or_else(|| panic!("no `{key}` in {novelty}"));
    // The known terrains' memory windows join (each class of several runs scored without its
    // run's windows; dirt road, recorded in one, cannot be), beside the new terrain's validation
    // partitions.
    let memory = json(&std::path::Path::new(model).join("model.json"))["exemplars"]["class_windows"].clone();
    let several_runs = memory[0].as_u64().unwrap() + memory[2].as_u64().unwrap();
    assert_eq!(count("exemplar_samples"), several_runs, "{novelty} ({memory})");
    assert!(
        count("held_out_recording_samples") > count("exemplar_samples") && count("calibration_samples") >= count("held_out_recording_samples"),
        "{novelty}"
    );
    // Measured: 0.234 by the base, 0.019 adapted (threshold 1.239; 1.190 set on the new
    // terrain's windows alone). Ploughed windows in the memory make unploughed ground's other
    // run less isolated; adapting never makes known ground look newer.
    assert!(after <= before.min(0.1), "adapting on ploughed ground moved the known runs' false alarms from {before:.3} to {after:.3}");
}
