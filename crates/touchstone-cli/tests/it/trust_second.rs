//! The second trust pass (issue 30): what a careless or hostile input did to a command, each now
//! a one-line error or the right behaviour. The loader-level cases are in touchstone-data's
//! `trust_inputs.rs` and `rosbag.rs`.

use crate::common::*;
use std::io::Write;
use std::process::Stdio;
use std::time::{Duration, Instant};

/// A tiny HAPTR-Light model trained for 2 epochs on a two-class `.ts` problem of `dims` channels
/// and 12 steps, in `dir/model` (the data is `dir/tiny.ts`).
fn tiny_model(dir: &Path, dims: usize) -> (PathBuf, String) {
    let data = format!("ts:{}", write(dir, "tiny.ts", &tiny_ts(dims, 24)));
    let model = dir.join("model");
    ok(&["train", "--data", &data, "--model", "haptr-light", "--epochs", "2", "--latency-calls", "10", "--out", model.to_str().unwrap()]);
    (model, data)
}

/// A tiny model of `dims` channels in its own folder, a sample of its data as CSV and what
/// `predict` prints for that sample.
struct Trained {
    _dir: tempfile::TempDir,
    model: PathBuf,
    sample: String,
    predicted: String,
}

fn trained(dims: usize) -> Trained {
    let dir = tempfile::tempdir().unwrap();
    let (model, _) = tiny_model(dir.path(), dims);
    let sample = sample_csv(dir.path(), dims);
    let predicted = ok(&["predict", "--model", model.to_str().unwrap(), "--input", &sample]);
    Trained { _dir: dir, model, sample, predicted }
}

/// One sample of the tiny problem as CSV rows.
fn sample_csv(dir: &Path, dims: usize) -> String {
    let rows: Vec<String> = (0..12).map(|t| (0..dims).map(|d| format!("{:.2}", (t + d) as f32 * 0.1)).collect::<Vec<_>>().join(",")).collect();
    write(dir, "sample.csv", &(rows.join("\n") + "\n"))
}

/// Runs `args` with `stdin` fed from another thread; (status success, stdout, stderr).
fn with_stdin(args: &[&str], stdin: Vec<u8>) -> (bool, String, String) {
    let mut child = bin().args(args).stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let mut pipe = child.stdin.take().unwrap();
    let feeder = std::thread::spawn(move || {
        let _ = pipe.write_all(&stdin);
    });
    let o = child.wait_with_output().unwrap();
    feeder.join().unwrap();
    (o.status.success(), String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

fn one_error_line(stderr: &str) -> String {
    let lines: Vec<&str> = stderr.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(lines.len(), 1, "one error line, got:\n{stderr}");
    assert!(!stderr.contains("panicked"), "no panic:\n{stderr}");
    lines[0].to_string()
}

#[test]
fn model_files_that_are_devices_or_fifos_are_refused_without_reading_them() {
    // Item 4: model.bpk / model.json linked to /dev/zero read 9–12 GB; a FIFO blocked forever.
    let Trained { model, sample, .. } = &trained(2);
    let m = model.to_str().unwrap();
    for file in ["model.bpk", "model.json"] {
        let keep = std::fs::read(model.join(file)).unwrap();
        std::fs::remove_file(model.join(file)).unwrap();
        std::os::unix::fs::symlink("/dev/zero", model.join(file)).unwrap();
        let e = fails(&["predict", "--model", m, "--input", sample]);
        assert!(e.contains(file) && e.contains("not a regular file"), "{file}: {e}");
        std::fs::remove_file(model.join(file)).unwrap();
        assert!(Command::new("mkfifo").arg(model.join(file)).status().unwrap().success());
        let started = Instant::now();
        let e = fails(&["predict", "--model", m, "--input", sample]);
        assert!(e.contains(file) && e.contains("FIFO"), "{file}: {e}");
        assert!(started.elapsed() < Duration::from_secs(60), "did not block");
        std::fs::remove_file(model.join(file)).unwrap();
        std::fs::write(model.join(file), keep).unwrap();
    }
    ok(&["predict", "--model", m, "--input", sample]);
}

#[path = "../../../touchstone-data/tests/it/mutate/inflating.rs"]
mod inflating;

#[test]
fn an_npz_whose_members_inflate_past_the_limit_is_refused_before_decompressing() {
    // Item 4: a 3.9 MB npz whose member inflates to 4 GB aborted (rc 134) under a memory limit.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("big.npz");
    inflating::write_inflating_npz(&p, 400 << 20);
    let on_disk = std::fs::metadata(&p).unwrap().len();
    assert!(on_disk < 8 << 20, "small on disk: {on_disk} bytes");
    let spec = format!("npz:{}", p.display());
    // Under a 0.25 GiB input limit the 400 MB of members are refused by their declared sizes.
    let o = bin().args(["inspect", &spec]).env("TOUCHSTONE_MAX_INPUT_GIB", "0.25").output().unwrap();
    assert!(!o.status.success());
    let e = one_error_line(&String::from_utf8_lossy(&o.stderr));
    assert!(e.contains("big.npz") && e.contains("inflate") && e.contains("TOUCHSTONE_MAX_INPUT_GIB"), "{e}");
    // Under an address-space limit below what they inflate to: an error, not an abort.
    let o = Command::new("bash")
        .args(["-c", &format!("ulimit -v 350000; exec {} inspect '{spec}'", env!("CARGO_BIN_EXE_touchstone"))])
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .unwrap();
    assert_ne!(o.status.code(), Some(134), "aborted: {}", String::from_utf8_lossy(&o.stderr));
    let e = one_error_line(&String::from_utf8_lossy(&o.stderr));
    assert!(e.contains("big.npz") && e.contains("GiB of memory"), "{e}");
}

#[test]
fn stream_lines_are_bounded_and_tabs_are_named() {
    // Item 5: a 150 MB line was held whole and echoed into a 157 MB error.
    let dir = tempfile::tempdir().unwrap();
    let (model, _) = tiny_model(dir.path(), 2);
    let m = model.to_str().unwrap();
    let mut long = b"1,".to_vec();
    long.extend(std::iter::repeat_n(b'7', 8 << 20));
    long.push(b'\n');
    for stdin in [long.clone(), long[..long.len() - 1].to_vec()] {
        let (ok, _, err) = with_stdin(&["predict", "--model", m, "--input", "-", "--stream"], stdin);
        assert!(!ok);
        let e = one_error_line(&err);
        assert!(e.contains("<stdin>:1") && e.contains("a line of more than"), "{}", &e[..e.len().min(300)]);
        assert!(err.len() < 1000, "the error is {} bytes", err.len());
    }
    // A long number in an otherwise short line is quoted by an excerpt only.
    let (ok, _, err) = with_stdin(&["predict", "--model", m, "--input", "-", "--stream"], format!("0.5,{}x\n", "9".repeat(20_000)).into_bytes());
    assert!(!ok && err.len() < 1000, "{} bytes", err.len());
    // Tab-separated rows say so.
    let (ok, _, err) = with_stdin(&["predict", "--model", m, "--input", "-", "--stream"], b"0.1\t0.2\n0.3\t0.4\n".to_vec());
    assert!(!ok);
    let e = one_error_line(&err);
    assert!(e.contains("<stdin>:1") && e.contains("tabs") && e.contains("comma-separated"), "{e}");
}

#[test]
fn more_classes_than_a_picture_holds_still_write_the_json_and_markdown() {
    // Item 6: 5,000 classes trained and then panicked drawing confusion.png.
    let dir = tempfile::tempdir().unwrap();
    let classes = 120;
    let names: Vec<String> = (0..classes).map(|c| format!("c{c}")).collect();
    let mut ts = format!("@problemName many\n@univariate true\n@classLabel true {}\n@data\n", names.join(" "));
    for i in 0..classes * 3 {
        let c = i % classes;
        let series: Vec<String> = (0..8).map(|t| format!("{:.3}", (c as f32 * 0.05) + (t as f32 * 0.01))).collect();
        ts += &format!("{}:c{c}\n", series.join(","));
    }
    let data = format!("ts:{}", write(dir.path(), "many.ts", &ts));
    let out = dir.path().join("m");
    let o = run(&[
        "train",
        "--data",
        &data,
        "--model",
        "haptr-light",
        "--epochs",
        "1",
        "--latency-calls",
        "10",
        "--holdout",
        "0.34",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no confusion.png above 100 classes"));
    let r = json(&out.join("report.json"));
    assert_eq!(r["confusion"].as_array().unwrap().len(), classes, "the matrix is in the JSON");
    assert!(!out.join("confusion.png").exists());
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("120 classes: the matrix is in report.json") && !md.contains("confusion.png"), "{md}");
}

#[test]
fn a_manifest_without_its_weights_checksum_is_refused_until_restamped() {
    // Item 7: removing `weights_sha256` switched the integrity check off.
    let Trained { model, sample, predicted: good, .. } = &trained(2);
    let m = model.to_str().unwrap();
    let mp = model.join("model.json");
    let mut manifest = json(&mp);
    let stamp = manifest["weights_sha256"].as_str().unwrap().to_string();
    manifest.as_object_mut().unwrap().remove("weights_sha256");
    std::fs::write(&mp, serde_json::to_string_pretty(&manifest).unwrap()).unwrap();
    let e = fails(&["predict", "--model", m, "--input", sample.as_str()]);
    assert!(e.contains("model.json") && e.contains("weights_sha256: missing") && e.contains(&format!("touchstone restamp {m}")), "{e}");
    // The same with a bit-flipped model.bpk: still refused, not served with other probabilities.
    let wp = model.join("model.bpk");
    let weights = std::fs::read(&wp).unwrap();
    let mut flipped = weights.clone();
    let at = flipped.len() - 9;
    flipped[at] ^= 0x10;
    std::fs::write(&wp, &flipped).unwrap();
    assert!(fails(&["predict", "--model", m, "--input", sample.as_str()]).contains("weights_sha256: missing"));
    // Restamped with the right weights, the folder serves the same predictions as before.
    std::fs::write(&wp, &weights).unwrap();
    let said = ok(&["restamp", m]);
    assert!(said.contains(&stamp), "{said}");
    assert_eq!(json(&mp)["weights_sha256"].as_str(), Some(stamp.as_str()));
    assert_eq!(ok(&["predict", "--model", m, "--input", sample.as_str()]), good.as_str());
}

#[test]
fn every_field_of_a_manifest_is_validated_at_load() {
    // Item 8: each of these loaded and predicted (72 of 80 samples printed as one class, ...).
    let Trained { model, sample, _dir: dir, .. } = trained(3);
    let mp = model.join("model.json");
    let good: Value = json(&mp);
    let cases: Vec<(&str, Box<dyn Fn(&mut Value)>, &str)> = vec![
        ("duplicated class names", Box::new(|m| m["class_names"] = serde_json::json!(["a", "a"])), "class_names[1]: `a` is also class_names[0]"),
        ("duplicated channel names", Box::new(|m| m["channel_names"] = serde_json::json!(["dim_0", "dim_1", "dim_0"])), "channel_names[2]"),
        ("an unknown model", Box::new(|m| m["model"] = serde_json::json!("haptr-xxl")), "model: unknown model `haptr-xxl`"),
        ("another family's name", Box::new(|m| m["model"] = serde_json::json!("tcn-light")), "not the configuration of a `tcn-light` network"),
        ("an unknown engine", Box::new(|m| m["engine"] = serde_json::json!("quantum")), "engine: `quantum`"),
        ("a modality naming channel 99", Box::new(|m| m["modalities"] = serde_json::json!([{"name": "x", "channels": [99]}])), "channel 99"),
        (
            "a repeated modality name",
            Box::new(|m| m["modalities"] = serde_json::json!([{"name": "x", "channels": [0]}, {"name": "x", "channels": [1]}])),
            "`x` twice",
        ),
        ("an empty modality name", Box::new(|m| m["modalities"] = serde_json::json!([{"name": "", "channels": [0]}])), "modalities[0].name: empty"),
        ("a NUL in a class name", Box::new(|m| m["class_names"] = serde_json::json!(["a\u{0}", "b"])), "control character"),
        ("a field the config does not have", Box::new(|m| m["config"]["n_levels"] = serde_json::json!(99)), "config.n_levels: not a field"),
    ];
    for (what, mutate, want) in cases {
        let mut m = good.clone();
        mutate(&mut m);
        std::fs::write(&mp, serde_json::to_string_pretty(&m).unwrap()).unwrap();
        let e = fails(&["predict", "--model", model.to_str().unwrap(), "--input", &sample]);
        assert!(e.contains("model.json") && e.contains(want), "{what}: {e}");
    }
    // A TCN manifest with HAPTR's sizes, or absurd ones, as the issue found them.
    let tcn = dir.path().join("tcn");
    ok(&[
        "train",
        "--data",
        &format!("ts:{}", dir.path().join("tiny.ts").display()),
        "--model",
        "tcn-light",
        "--epochs",
        "1",
        "--latency-calls",
        "10",
        "--out",
        tcn.to_str().unwrap(),
    ]);
    let tp = tcn.join("model.json");
    let good_tcn = json(&tp);
    for (field, value, want) in [
        ("n_layers", serde_json::json!(99), "config.n_layers: not a field"),
        ("d_model", serde_json::json!(1e6), "config"),
        ("levels", serde_json::json!(99), "config.levels: 99"),
    ] {
        let mut m = good_tcn.clone();
        m["config"][field] = value;
        std::fs::write(&tp, serde_json::to_string_pretty(&m).unwrap()).unwrap();
        let e = fails(&["predict", "--model", tcn.to_str().unwrap(), "--input", &sample]);
        assert!(e.contains("model.json") && e.contains(want), "{field}: {e}");
    }
}

#[test]
fn empty_modality_names_and_nul_characters_are_refused_at_the_loader() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "tiny.ts", &tiny_ts(3, 8));
    let e = fails(&["inspect", &format!("ts:{p}?modalities=:0-2")]);
    assert!(e.contains("empty name"), "{e}");
    let e = fails(&[
        "inspect",
        &format!(
            "ts:{}",
            write(dir.path(), "nul.ts", &tiny_ts(2, 8).replace("@classLabel true a b", "@classLabel true a\u{0} b").replace(":a\n", ":a\u{0}\n"))
        ),
    ]);
    assert!(e.contains("control character"), "{e}");
}

#[test]
fn eval_refuses_windows_longer_than_the_model_as_predict_does() {
    // Item 9: eval of 24-step samples with a 12-step model ran silently on cropped windows.
    let dir = tempfile::tempdir().unwrap();
    let (model, _) = tiny_model(dir.path(), 2);
    let long: String = tiny_ts(2, 24)
        .lines()
        .map(|l| {
            if l.starts_with('@') {
                l.to_string()
            } else {
                let (dims, label) = l.rsplit_once(':').unwrap();
                let doubled: Vec<String> = dims.split(':').map(|d| format!("{d},{d}")).collect();
                format!("{}:{label}", doubled.join(":"))
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    let data = format!("ts:{}", write(dir.path(), "long.ts", &(long + "\n")));
    let out = dir.path().join("eval");
    let e = fails(&["eval", "--model", model.to_str().unwrap(), "--data", &data, "--split", "all", "--out", out.to_str().unwrap()]);
    assert!(e.contains("long.ts") && e.contains("24 time steps, the model reads 12") && e.contains("--length-mismatch crop"), "{e}");
    // The same escape hatch as predict's: scored on the first 12 steps, said so.
    let o = run(&[
        "eval",
        "--model",
        model.to_str().unwrap(),
        "--data",
        &data,
        "--split",
        "all",
        "--length-mismatch",
        "crop",
        "--latency-calls",
        "10",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        o.status.success() && String::from_utf8_lossy(&o.stderr).contains("were cut to their first 12"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let rows: String = (0..24).map(|t| format!("{t},{t}\n")).collect();
    let e = fails(&["predict", "--model", model.to_str().unwrap(), "--input", &write(dir.path(), "long.csv", &rows)]);
    assert!(e.contains("24 time steps, the model reads 12"), "{e}");
}

#[test]
fn a_damaged_stage_beside_a_good_model_is_set_aside_and_the_model_served() {
    // Item 10: a garbage `.commit.ready/` was moved into place by `predict` (model.json became
    // 8 bytes).
    let Trained { model, sample, predicted: good, .. } = &trained(2);
    let m = model.to_str().unwrap();
    let manifest = std::fs::read(model.join("model.json")).unwrap();
    let ready = model.join(".commit.ready");
    std::fs::create_dir_all(&ready).unwrap();
    std::fs::write(ready.join("model.json"), "garbage\n").unwrap();
    let o = run(&["predict", "--model", m, "--input", sample.as_str()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(String::from_utf8_lossy(&o.stdout), good.as_str());
    assert!(String::from_utf8_lossy(&o.stderr).contains("set aside"), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read(model.join("model.json")).unwrap(), manifest, "the good manifest is untouched");
    assert!(!ready.exists() && model.join(".commit.rejected/model.json").exists());
    // A stage whose list does not match its files (a changed byte) is set aside the same way.
    std::fs::create_dir_all(&ready).unwrap();
    std::fs::write(ready.join("model.json"), &manifest).unwrap();
    let mut other = manifest.clone();
    *other.last_mut().unwrap() = b' ';
    std::fs::write(ready.join(".commit.sha256"), format!("{}  model.json\n", touchstone_data_sha256(&other))).unwrap();
    assert_eq!(ok(&["predict", "--model", m, "--input", sample.as_str()]), good.as_str());
    assert!(!ready.exists() && model.join(".commit.rejected/.commit.sha256").exists());
    // A stage whose listed file is a FIFO: set aside without blocking on it.
    std::fs::create_dir_all(&ready).unwrap();
    assert!(Command::new("mkfifo").arg(ready.join("model.json")).status().unwrap().success());
    std::fs::write(ready.join(".commit.sha256"), format!("{}  model.json\n", touchstone_data_sha256(&manifest))).unwrap();
    assert_eq!(ok(&["predict", "--model", m, "--input", sample.as_str()]), good.as_str());
    assert!(!ready.exists());
}

#[test]
fn a_reader_that_cannot_take_the_lock_reads_the_whole_committed_stage() {
    // Item 10: while a writer holds the folder (here: this test holds its lock), a reader reads
    // the committed stage's files where they are, never the folder's older ones beside them.
    let dir = tempfile::tempdir().unwrap();
    let (old, _) = tiny_model(dir.path(), 2);
    let other = tempfile::tempdir().unwrap();
    let (new, _) = tiny_model(other.path(), 2);
    let sample = sample_csv(dir.path(), 2);
    let want = ok(&["predict", "--model", new.to_str().unwrap(), "--input", &sample]);
    let ready = old.join(".commit.ready");
    std::fs::create_dir_all(&ready).unwrap();
    let mut list = String::new();
    for f in ["model.bpk", "model.json"] {
        let bytes = std::fs::read(new.join(f)).unwrap();
        std::fs::write(ready.join(f), &bytes).unwrap();
        list += &format!("{}  {f}\n", touchstone_data_sha256(&bytes));
    }
    std::fs::write(ready.join(".commit.sha256"), list).unwrap();
    // As after the first rename of the roll-forward: the new weights are in place already.
    std::fs::rename(ready.join("model.bpk"), old.join("model.bpk")).unwrap();
    let lock = std::fs::OpenOptions::new().create(true).truncate(false).write(true).open(old.join(".touchstone.lock")).unwrap();
    lock.lock().unwrap();
    assert_eq!(ok(&["predict", "--model", old.to_str().unwrap(), "--input", &sample]), want);
    assert!(ready.join("model.json").exists(), "the reader moved nothing");
    drop(lock);
    // With the lock free, the next reader finishes the commit.
    assert_eq!(ok(&["predict", "--model", old.to_str().unwrap(), "--input", &sample]), want);
    assert!(!ready.exists());
}

use touchstone_data::io::sha256_hex as touchstone_data_sha256;

#[test]
fn an_output_is_never_written_into_its_input() {
    // Item 11: `predict --input rosbag:DIR --out DIR/run_1.mcap` rewrote the input bag in place;
    // `train --out` inside a data root made the root unloadable.
    let dir = tempfile::tempdir().unwrap();
    let (model, data) = tiny_model(dir.path(), 2);
    let root = dir.path().join("root");
    let p = write(&root, "tiny.ts", &tiny_ts(2, 24));
    let inside = root.join("m");
    let e = fails(&["train", "--data", &format!("ts:{}", root.join("tiny.ts").display()), "--model", "haptr-light", "--out", p.as_str()]);
    assert!(e.contains("is the input"), "{e}");
    let e = fails(&["cv", "--data", &format!("ts:{}", root.display()), "--model", "haptr-light", "--out", inside.to_str().unwrap()]);
    assert!(e.contains("is inside the input"), "{e}");
    assert!(!inside.exists(), "refused before anything was written");
    let e = fails(&["eval", "--model", model.to_str().unwrap(), "--data", &data, "--split", "all", "--out", &data["ts:".len()..]]);
    assert!(e.contains("is the input"), "{e}");
    let Some(d) = shared() else { return };
    let bags = dir.path().join("bags");
    std::fs::create_dir_all(bags.join("CONCRETE")).unwrap();
    std::fs::copy(d.join("vulpi_bags/CONCRETE/run_1/run_1.mcap"), bags.join("CONCRETE/run_1.mcap")).unwrap();
    let before = std::fs::read(bags.join("CONCRETE/run_1.mcap")).unwrap();
    let e = fails(&[
        "predict",
        "--model",
        model.to_str().unwrap(),
        "--input",
        &format!("rosbag:{}", bags.display()),
        "--out",
        bags.join("CONCRETE/run_1.mcap").to_str().unwrap(),
    ]);
    assert!(e.contains("is inside the input"), "{e}");
    assert_eq!(std::fs::read(bags.join("CONCRETE/run_1.mcap")).unwrap(), before);
}

/// A Vulpi layout of two classes at `rate` Hz: 12 s of IMU and a 15 Hz wheel log each.
fn vulpi_at(dir: &Path, rate: f32) {
    for (k, class) in ["A", "B"].iter().enumerate() {
        let mut imu = String::from("time,wx,wy,wz,ax,ay,az\n");
        for i in 0..(12.0 * rate) as usize {
            let t = i as f32 / rate;
            let v = ((t * (3.0 + 4.0 * k as f32)).sin() * 0.5) as f64;
            imu += &format!("{t},{v},0.2,0.3,0.4,0.5,9.8\n");
        }
        let mut pro = String::from("time,velL,velR,curL,curR\n");
        for i in 0..180 {
            pro += &format!("{},{},1,2,3\n", i as f32 / 15.0, k);
        }
        write(dir, &format!("{class}/imu_1.csv"), &imu);
        write(dir, &format!("{class}/pro_1.csv"), &pro);
    }
}

#[test]
fn spectrogram_defaults_are_seconds_turned_into_steps_at_the_data_rate() {
    // Item 13: the 20-step / 10-step defaults were 0.2 s / 0.1 s frames at 100 Hz.
    let dir = tempfile::tempdir().unwrap();
    for (rate, window, hop) in [(50.0, 20, 10), (100.0, 40, 20)] {
        let root = dir.path().join(format!("r{rate}"));
        vulpi_at(&root, rate);
        let out = dir.path().join(format!("m{rate}"));
        let data = format!("vulpi:{}?stride=0.5", root.display());
        let train = |features: &str, out: &Path| {
            let args =
                ["train", "--data", &data, "--model", "haptr-light", "--features", features, "--epochs", "1", "--latency-calls", "10", "--out"];
            ok(&[&args[..], &[out.to_str().unwrap()]].concat());
        };
        train("spectrogram", &out);
        let sp = &json(&out.join("model.json"))["features"]["front_end"];
        assert_eq!((sp["window"].as_u64(), sp["hop"].as_u64()), (Some(window), Some(hop)), "{rate} Hz: {sp}");
        assert_eq!(sp["rate_hz"].as_f64(), Some(rate as f64));
        assert_eq!(json(&out.join("report.json"))["training"]["front_end"]["window"].as_u64(), Some(window), "stated in the report");
        // Steps are still steps.
        let out = dir.path().join(format!("s{rate}"));
        train("spectrogram:window=16,hop=8", &out);
        let sp = &json(&out.join("model.json"))["features"]["front_end"];
        assert_eq!((sp["window"].as_u64(), sp["hop"].as_u64()), (Some(16), Some(8)));
    }
    // A `.ts` set has no rate: seconds given explicitly are refused (the defaults keep their
    // 50 Hz steps, with a note).
    let data = format!("ts:{}", write(dir.path(), "tiny.ts", &tiny_ts(2, 24)));
    let out = dir.path().join("t");
    let e = fails(&["train", "--data", &data, "--model", "haptr-light", "--features", "spectrogram:window=0.3s", "--out", out.to_str().unwrap()]);
    assert!(e.contains("needs the data's sampling rate"), "{e}");
}
