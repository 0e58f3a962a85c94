//! `touchstone export --format onnx` (issue 34), checked by readers that are not ours: the
//! `onnx` package's full checker and ONNX Runtime's CPU provider, which must give the
//! probabilities (or values) `touchstone predict` gives on the same raw test samples within
//! 1e-4, with batches of 1, 7 and 256 from the dynamic-batch graph and one at a time from the
//! `--batch 1` graph.

use crate::common::*;

/// Runs every exported graph of `job` (JSON: `samples` `[n][T][C]`, `graphs` [{dynamic, one}])
/// and prints, per graph, the outputs of each batch size and the graph's metadata.
const RUN_ONNX: &str = r#"
import json, sys
import numpy as np
import onnx, onnxruntime as ort

job = json.load(open(sys.argv[1]))
x = np.asarray(job["samples"], dtype=np.float32)
streams = {k: [np.asarray(s, dtype=np.float32).reshape(len(s), -1) for s in v] for k, v in job["streams"].items()}
result = []
for g in job["graphs"]:
    for path in (g["dynamic"], g["one"]):
        onnx.checker.check_model(onnx.load(path), full_check=True)
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    run = lambda path: ort.InferenceSession(path, opts, providers=["CPUExecutionProvider"])
    dyn, one = run(g["dynamic"]), run(g["one"])
    out = g["output"]
    signal = {name: idx for name, idx in g["inputs"] if idx is not None}
    shapes = {i.name: i.shape for i in dyn.get_inputs()}

    def feed(ix):
        # A signal input gets its channels of the raw samples (a fusion model: one per
        # modality); a stream its recordings, padded with zeros to the input's steps, and
        # NAME_steps their real lengths.
        d = {}
        for name, shape in shapes.items():
            if name in signal:
                d[name] = np.ascontiguousarray(x[ix][:, :, signal[name]])
            elif name in streams:
                arr = np.zeros((len(ix), shape[1], shape[2]), dtype=np.float32)
                for r, k in enumerate(ix):
                    rec = streams[name][k][: shape[1]]
                    arr[r, : len(rec)] = rec
                d[name] = arr
            else:
                base = name[: -len("_steps")]
                d[name] = np.array([min(len(streams[base][k]), shapes[base][1]) for k in ix], dtype=np.int64)
        return d

    n = len(x)
    by_batch = {}
    by_batch["1"] = np.concatenate([one.run([out], feed([i]))[0] for i in range(n)])
    by_batch["7"] = np.concatenate([dyn.run([out], feed(list(range(i, min(i + 7, n)))))[0] for i in range(0, n, 7)])
    # Whole batches of 256: a shorter last one is filled up with its own samples repeated.
    chunks = []
    for i in range(0, n, 256):
        part = list(range(i, min(i + 256, n)))
        big = (part * -(-256 // len(part)))[:256]
        chunks.append(dyn.run([out], feed(big))[0][: len(part)])
    by_batch["256"] = np.concatenate(chunks)
    if "novelty" in [o.name for o in dyn.get_outputs()]:
        by_batch["novelty"] = np.concatenate([dyn.run(["novelty"], feed(list(range(i, min(i + 7, n)))))[0] for i in range(0, n, 7)])
    meta = dyn.get_modelmeta().custom_metadata_map
    io = {i.name: i.shape for i in dyn.get_inputs() + dyn.get_outputs()}
    result.append({k: v.tolist() for k, v in by_batch.items()} | {"metadata": meta, "shapes": io})
print(json.dumps(result))
"#;

/// A signal as `[T][C]` JSON rows.
fn rows(s: &touchstone_data::Signal) -> Value {
    Value::Array(s.data.chunks(s.channels).map(|row| serde_json::json!(row)).collect())
}

/// Raw samples of `spec` as `[n][T][C]` JSON values.
fn raw_samples(spec: &str) -> Value {
    let ds = touchstone_data::load(spec).unwrap();
    Value::Array(ds.samples.iter().map(|s| rows(&s.signal)).collect())
}

/// The modalities of `spec` at their own rates: `{name: [n][T_s][C_s]}` (each recording its own
/// length).
fn raw_streams(spec: &str) -> Value {
    let ds = touchstone_data::load(spec).unwrap();
    let mut out = serde_json::Map::new();
    for (i, st) in ds.streams.iter().enumerate() {
        out.insert(st.name.clone(), Value::Array(ds.samples.iter().map(|s| rows(&s.streams[i])).collect()));
    }
    Value::Object(out)
}

/// Trains each of `models` (a name and its extra `train` flags) on `train_spec` twice — for 3
/// epochs, and a random one (1 epoch at learning rate 0: the initial weights) — exports each
/// both ways, runs them on `test_spec` in ONNX Runtime and compares with `predict`. MiniROCKET
/// is fitted once (it has no epochs, and nothing random to leave untrained).
fn check_family(python: &Path, dir: &Path, train_spec: &str, test_spec: &str, models: &[(&str, &[&str])], regression: bool) {
    let classical = |m: &str| m.starts_with("minirocket");
    let runs: Vec<(String, &str, &[&str])> = models
        .iter()
        .flat_map(|&(m, extra)| {
            let random = (!classical(m)).then(|| (format!("{m}-random"), m, extra));
            std::iter::once((m.to_string(), m, extra)).chain(random)
        })
        .collect();
    let mut graphs = Vec::new();
    for (name, m, extra) in &runs {
        let folder = dir.join(name);
        let f = folder.to_str().unwrap();
        let budget: &[&str] = match name {
            _ if classical(m) => &[],
            _ if name.ends_with("-random") => &["--epochs", "1", "--lr", "0"],
            _ => &["--epochs", "3"],
        };
        let mut args = vec!["train", "--data", train_spec, "--model", m, "--latency-calls", "1", "--out", f];
        args.extend_from_slice(budget);
        args.extend_from_slice(extra);
        ok(&args);
        let (dynamic, one) = (dir.join(format!("{name}.onnx")), dir.join(format!("{name}-1.onnx")));
        let summary: Value = serde_json::from_str(ok(&["export", "--model", f, "--out", dynamic.to_str().unwrap()]).trim()).unwrap();
        assert_eq!(summary["model"], *m);
        assert_eq!(summary["opset"], 17);
        ok(&["export", "--model", f, "--format", "onnx", "--batch", "1", "--out", one.to_str().unwrap()]);
        // Each input's raw channels, as indices of the model's (the test data's) channels.
        let names = json(&folder.join("model.json"))["channel_names"].clone();
        // (A stream's channels are not the signal's: its input is fed from the recordings.)
        let position = |c: &Value| names.as_array().unwrap().iter().position(|n| n == c);
        let inputs: Vec<Value> = summary["input_channels"]
            .as_array()
            .unwrap()
            .iter()
            .map(|io| serde_json::json!([io[0], io[1].as_array().unwrap().iter().map(position).collect::<Option<Vec<_>>>()]))
            .collect();
        graphs.push(serde_json::json!({
            "dynamic": dynamic, "one": one, "inputs": inputs, "output": if regression { "value" } else { "probabilities" }
        }));
    }
    let job = dir.join("job.json");
    let job_text = serde_json::json!({"samples": raw_samples(test_spec), "streams": raw_streams(test_spec), "graphs": graphs});
    std::fs::write(&job, job_text.to_string()).unwrap();
    let o = Command::new(python).args(["-c", RUN_ONNX, job.to_str().unwrap()]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let results: Vec<Value> = serde_json::from_slice(&o.stdout).unwrap();
    for ((name, model, _), r) in runs.iter().zip(&results) {
        let m = name.as_str();
        let predicted: Vec<Value> = ok(&["predict", "--model", dir.join(m).to_str().unwrap(), "--input", test_spec])
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        let want: Vec<Vec<f64>> = predicted
            .iter()
            .map(|p| {
                if regression {
                    vec![p["value"].as_f64().unwrap()]
                } else {
                    p["probabilities"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect()
                }
            })
            .collect();
        // How much the outputs vary over the test set: an export error inside the network must
        // show against it, so the comparison is relative to it too (a stiffness net trained for a
        // few epochs gives nearly the same value for every sample).
        let flat: Vec<f64> = want.iter().flatten().copied().collect();
        let mean = flat.iter().sum::<f64>() / flat.len() as f64;
        let spread = (flat.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / flat.len() as f64).sqrt();
        assert!(spread > 0.0, "{m}: predict gives one value for every sample");
        for batch in ["1", "7", "256"] {
            let got = r[batch].as_array().unwrap();
            assert_eq!(got.len(), want.len(), "{m} batch {batch}");
            let mut worst = 0f64;
            for (g, w) in got.iter().zip(&want) {
                for (a, b) in g.as_array().unwrap().iter().zip(w) {
                    // A regressor's value is in the target's units: compare relative to its size.
                    let tol = if regression { 1e-4 * b.abs().max(1.0) } else { 1e-4 };
                    let d = (a.as_f64().unwrap() - b).abs();
                    worst = worst.max(d);
                    assert!(d <= tol, "{m} batch {batch}: onnxruntime {a} vs predict {b}");
                }
            }
            eprintln!("{m}: batch {batch}, {} samples, largest difference {worst:.2e} (outputs' SD {spread:.2e})", want.len());
            // (Plus what f32 can resolve at the outputs' size: an untrained regressor's values are
            // one value in N/m give or take a few hundredths, and their last bits are rounding.)
            let resolution = 4.0 * f64::from(f32::EPSILON) * flat.iter().fold(0f64, |m, v| m.max(v.abs()));
            assert!(worst <= 1e-3 * spread + resolution, "{m} batch {batch}: largest difference {worst:.2e} against the outputs' SD {spread:.2e}");
        }
        // A single-label classifier's novelty output (the energy of its logits, as predict's
        // `energy`: the graph has no exemplar memory), and the calibration in the metadata.
        let model_json = json(&dir.join(m).join("model.json"));
        match predicted[0].get("novelty") {
            Some(_) => {
                let got = r["novelty"].as_array().unwrap_or_else(|| panic!("{m}: no `novelty` output"));
                for (i, (g, p)) in got.iter().zip(&predicted).enumerate() {
                    let (a, b) = (g.as_f64().unwrap(), p["energy"].as_f64().unwrap());
                    assert!((a - b).abs() <= 1e-4 * b.abs().max(1.0), "{m} sample {i}: novelty {a} in onnxruntime, energy {b} from predict");
                }
                let meta: Value = serde_json::from_str(r["metadata"]["touchstone.novelty"].as_str().unwrap()).unwrap();
                assert_eq!(meta, model_json["novelty"], "{m}");
            }
            None => assert!(r.get("novelty").is_none(), "{m}: a novelty output predict does not give"),
        }
        let meta = &r["metadata"];
        assert_eq!(meta["touchstone.model"], *model);
        let channels: Value = serde_json::from_str(meta["touchstone.channel_names"].as_str().unwrap()).unwrap();
        assert_eq!(channels, json(&dir.join(m).join("model.json"))["channel_names"]);
        if !regression {
            let classes: Value = serde_json::from_str(meta["touchstone.class_names"].as_str().unwrap()).unwrap();
            assert_eq!(classes, json(&dir.join(m).join("model.json"))["class_names"]);
        }
    }
}

/// The reference PyTorch HAPTR / HAPTR2 forward pass (docs/results/torch_train_bench.py's
/// modules, in inference mode), written in numpy over a `--format safetensors` file's tensors by
/// their PyTorch names and layouts; prints each model's class probabilities on the raw samples.
const RUN_PYTORCH_LAYOUT: &str = r#"
import json, math, sys
import numpy as np
from safetensors import safe_open

job = json.load(open(sys.argv[1]))
raw = np.asarray(job["samples"], dtype=np.float64)
erf = np.vectorize(math.erf)

def softmax(a, axis):
    e = np.exp(a - a.max(axis=axis, keepdims=True))
    return e / e.sum(axis=axis, keepdims=True)

result = []
for path in job["files"]:
    with safe_open(path, "np") as f:
        meta = f.metadata()
        w = {k: f.get_tensor(k).astype(np.float64) for k in f.keys()}
    cfg = json.loads(meta["touchstone.config"])
    x = (raw - np.array(json.loads(meta["touchstone.channel_mean"]))) / np.array(json.loads(meta["touchstone.channel_sd"]))
    lin = lambda p, h: h @ w[p + ".weight"].T + w[p + ".bias"]
    def ln(p, h):
        mu, var = h.mean(-1, keepdims=True), h.var(-1, keepdims=True)
        return (h - mu) / np.sqrt(var + 1e-5) * w[p + ".weight"] + w[p + ".bias"]
    def bn(p, h):  # channels on axis 1
        shape = (1, -1) + (1,) * (h.ndim - 2)
        r = lambda k: w[p + k].reshape(shape)
        return (h - r(".running_mean")) / np.sqrt(r(".running_var") + 1e-5) * r(".weight") + r(".bias")
    gelu = lambda h: 0.5 * h * (1 + erf(h / math.sqrt(2)))
    def haptr(pre, h):
        h = ln(pre + "projection_norm", lin(pre + "projection", h)) + w[pre + "positions"]
        n, t, d = h.shape
        heads = cfg["n_heads"]
        for i in range(cfg["n_layers"]):
            p = f"{pre}encoder.layers.{i}"
            qkv = h @ w[p + ".self_attn.in_proj_weight"].T + w[p + ".self_attn.in_proj_bias"]
            q, k, v = (a.reshape(n, t, heads, d // heads).transpose(0, 2, 1, 3) for a in np.split(qkv, 3, axis=-1))
            att = softmax(q @ k.transpose(0, 1, 3, 2) / math.sqrt(d // heads), -1) @ v
            h = ln(p + ".norm1", h + lin(p + ".self_attn.out_proj", att.transpose(0, 2, 1, 3).reshape(n, t, d)))
            h = ln(p + ".norm2", h + lin(p + ".linear2", gelu(lin(p + ".linear1", h))))
        h = ln(pre + "encoder.norm", h)
        return lin(pre + "head", bn(pre + "time_norm", h.mean(axis=2)))
    if cfg["modality_attention"]:
        mods = []
        for j, ch in enumerate(cfg["modalities"]):
            xm = x[:, :, ch].transpose(0, 2, 1)  # [n, c_m, T]
            y = np.einsum("oc,nct->not", w[f"attention.convs.{j}.weight"][:, :, 0], xm) + w[f"attention.convs.{j}.bias"][None, :, None]
            mods.append(gelu(bn(f"attention.norms.{j}", y)))
        mods = np.concatenate(mods, axis=1)  # [n, M, T]
        q, k, v = lin("attention.query", mods.transpose(0, 2, 1)), lin("attention.key", mods), lin("attention.value", mods)
        weights = softmax(q @ k.transpose(0, 2, 1) / math.sqrt(len(cfg["modalities"])), 2)
        logits = haptr("body.", np.concatenate([x, lin("attention.output", weights @ v)], axis=2))
    else:
        logits = haptr("", x)
    result.append({"probabilities": softmax(logits, 1).tolist(), "keys": sorted(w), "metadata": meta})
print(json.dumps(result))
"#;

#[test]
fn safetensors_in_the_reference_pytorch_layout_give_predicts_probabilities() {
    let (Some(d), Some(python)) = (shared(), python_with(&["safetensors", "numpy"])) else { return };
    let dir = tempfile::tempdir().unwrap();
    let bm = d.join("BasicMotions");
    let train = format!("ts:{}?modalities=acc:0-2,gyro:3-5", bm.display());
    let test = format!("ts:{}?modalities=acc:0-2,gyro:3-5", bm.join("BasicMotions_TEST.ts").display());
    let models = ["haptr-light", "haptr2-light"];
    let mut files = Vec::new();
    for m in models {
        let folder = dir.path().join(m);
        ok(&["train", "--data", &train, "--model", m, "--epochs", "3", "--latency-calls", "1", "--out", folder.to_str().unwrap()]);
        let file = dir.path().join(format!("{m}.safetensors"));
        let summary: Value = serde_json::from_str(
            ok(&["export", "--model", folder.to_str().unwrap(), "--format", "safetensors", "--out", file.to_str().unwrap()]).trim(),
        )
        .unwrap();
        assert_eq!(summary["format"], "safetensors");
        files.push(file);
    }
    let job = dir.path().join("job.json");
    std::fs::write(&job, serde_json::json!({"samples": raw_samples(&test), "files": files}).to_string()).unwrap();
    let o = Command::new(&python).args(["-c", RUN_PYTORCH_LAYOUT, job.to_str().unwrap()]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let results: Vec<Value> = serde_json::from_slice(&o.stdout).unwrap();
    for (m, r) in models.iter().zip(&results) {
        let predicted: Vec<Value> = ok(&["predict", "--model", dir.path().join(m).to_str().unwrap(), "--input", &test])
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        let mut worst = 0f64;
        for (got, want) in r["probabilities"].as_array().unwrap().iter().zip(&predicted) {
            for (a, b) in got.as_array().unwrap().iter().zip(want["probabilities"].as_array().unwrap()) {
                worst = worst.max((a.as_f64().unwrap() - b.as_f64().unwrap()).abs());
            }
        }
        eprintln!("{m}: the reference layout in numpy vs predict, largest difference {worst:.2e}");
        assert!(worst < 1e-4, "{m}: {worst:.2e}");
        let keys: Vec<&str> = r["keys"].as_array().unwrap().iter().map(|k| k.as_str().unwrap()).collect();
        // The names PyTorch's modules give their state (nn.TransformerEncoder, nn.BatchNorm1d).
        let body = if *m == "haptr2-light" { "body." } else { "" };
        for k in [
            "encoder.layers.0.self_attn.in_proj_weight",
            "encoder.layers.0.norm2.bias",
            "encoder.norm.weight",
            "time_norm.num_batches_tracked",
            "head.bias",
        ] {
            assert!(keys.contains(&format!("{body}{k}").as_str()), "{m}: no `{body}{k}` in {keys:?}");
        }
        assert_eq!(r["metadata"]["touchstone.model"], *m);
    }
}

#[test]
fn exported_classifiers_give_predicts_probabilities_in_onnx_runtime() {
    let (Some(d), Some(python)) = (shared(), python_with(&["onnx", "onnxruntime", "numpy"])) else { return };
    let dir = tempfile::tempdir().unwrap();
    let bm = d.join("BasicMotions");
    let train = format!("ts:{}?modalities=acc:0-2,gyro:3-5", bm.display());
    let test = format!("ts:{}?modalities=acc:0-2,gyro:3-5", bm.join("BasicMotions_TEST.ts").display());
    check_family(&python, dir.path(), &train, &test, &[("haptr-light", &[]), ("haptr2-light", &[]), ("tcn-light", &[]), ("cnn-rnn", &[])], false);
}

#[test]
fn exported_stiffness_regressors_give_predicts_values_in_onnx_runtime() {
    let (Some(d), Some(python)) = (shared(), python_with(&["onnx", "onnxruntime", "numpy"])) else { return };
    let dir = tempfile::tempdir().unwrap();
    let covid = d.join("Covid3Month");
    let train = format!("ts:{}", covid.display());
    let test = format!("ts:{}", covid.join("Covid3Month_TEST.ts").display());
    check_family(&python, dir.path(), &train, &test, &[("cnn", &[]), ("cnn-lstm", &[]), ("cnn-bilstm", &[])], true);
}

/// The stiffness regressors on the data they are made for: squeezes of the simulated soft
/// gripper (MuJoCo), 80 to train on and 40 fresh ones (another seed) to compare on.
#[cfg(feature = "mujoco")]
#[test]
fn exported_stiffness_regressors_on_simulated_squeezes_give_predicts_values() {
    let Some(python) = python_with(&["onnx", "onnxruntime", "numpy"]) else { return };
    let dir = tempfile::tempdir().unwrap();
    let (train, fresh) = (dir.path().join("train"), dir.path().join("fresh"));
    for (out, episodes, seed) in [(&train, "80", "5"), (&fresh, "40", "6")] {
        ok(&["simulate", "gripper", "--shapes", "box", "--episodes", episodes, "--seed", seed, "--out", out.to_str().unwrap()]);
    }
    let (train, fresh) = (format!("npz:{}", train.display()), format!("npz:{}", fresh.display()));
    check_family(&python, &dir.path().join("models"), &train, &fresh, &[("cnn", &[]), ("cnn-lstm", &[]), ("cnn-bilstm", &[])], true);
}

/// The spectrogram front-end inside the graph, on the wheeled-robot terrain set (10 channels at
/// 50 Hz, 1.7 s windows): HAPTR2 on the published front-end (its modalities are the IMU's and
/// the wheels' bins), the spectrogram CNN on a Hann-tapered one with an even frame (so a
/// Nyquist bin). The test windows start at other times than the training windows. (`log=true`
/// exports too, but there a bin of near-zero amplitude differs between the FFT and the graph's
/// DFT by rounding the logarithm magnifies: up to 2.4e-4 in a probability on this set.)
#[test]
fn exported_spectrogram_models_give_predicts_probabilities_in_onnx_runtime() {
    let (Some(d), Some(python)) = (shared(), python_with(&["onnx", "onnxruntime", "numpy"])) else { return };
    let dir = tempfile::tempdir().unwrap();
    let root = d.join("vulpi_terrain");
    let train = format!("vulpi:{}?stride=1.7", root.display());
    let test = format!("vulpi:{}?stride=2.9", root.display());
    let models: &[(&str, &[&str])] =
        &[("haptr2-light", &["--features", "spectrogram"]), ("cnn-spectrogram", &["--features", "spectrogram:window=16,hop=8,taper=hann"])];
    check_family(&python, dir.path(), &train, &test, models, false);
}

/// The fusion models, one graph input per modality: every head (late, mixture of experts, mid,
/// low-rank) on BasicMotions' accelerometer and gyroscope, the wheeled-robot terrain set with
/// its wheel at its own rate, and an image modality.
#[test]
fn exported_fusion_models_give_predicts_probabilities_in_onnx_runtime() {
    let (Some(d), Some(python)) = (shared(), python_with(&["onnx", "onnxruntime", "numpy"])) else { return };
    let dir = tempfile::tempdir().unwrap();
    let bm = d.join("BasicMotions");
    let train = format!("ts:{}?modalities=acc:0-2,gyro:3-5", bm.display());
    let test = format!("ts:{}?modalities=acc:0-2,gyro:3-5", bm.join("BasicMotions_TEST.ts").display());
    let models: &[(&str, &[&str])] = &[("fusion-late", &[]), ("fusion-moe", &[]), ("fusion-mid", &[]), ("fusion-lmf", &[])];
    check_family(&python, &dir.path().join("basic-motions"), &train, &test, models, false);
    // The wheel at its own rate (15 Hz beside the IMU's 50 Hz): windows hold 25 or 26 of its
    // steps, so the graph's `wheel_steps` input and the padding it ignores are exercised.
    let vulpi = d.join("vulpi_terrain");
    let (train, test) = (format!("vulpi:{}?rates=native&stride=1.7", vulpi.display()), format!("vulpi:{}?rates=native&stride=2.9", vulpi.display()));
    check_family(&python, &dir.path().join("vulpi"), &train, &test, &[("fusion-late", &[])], false);
    // A 12 × 12 image beside a time series.
    let images = image_npz(&dir.path().join("images-data"));
    check_family(&python, &dir.path().join("images"), &images, &images, &[("fusion-mid", &[])], false);
}

/// Multi-label models: one sigmoid per label (a synthetic set of three overlapping labels).
#[test]
fn exported_multi_label_models_give_predicts_label_probabilities_in_onnx_runtime() {
    let Some(python) = python_with(&["onnx", "onnxruntime", "numpy"]) else { return };
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    std::fs::create_dir_all(&data).unwrap();
    let spec = multilabel_npz(&data);
    check_family(&python, dir.path(), &spec, &spec, &[("fusion-mid", &[]), ("tcn-light", &[])], false);
}

/// MiniROCKET's transform and heads: the ridge (one-hot probabilities: the same class for every
/// test sample) and the Adam-trained softmax head on BasicMotions, the ridge regressor on
/// Covid3Month. A feature is a count of responses above a bias, so any response computed in
/// another order would show as a flipped class or a changed value.
#[test]
fn exported_minirocket_gives_predicts_probabilities_and_values_in_onnx_runtime() {
    let (Some(d), Some(python)) = (shared(), python_with(&["onnx", "onnxruntime", "numpy"])) else { return };
    let dir = tempfile::tempdir().unwrap();
    let bm = d.join("BasicMotions");
    let (train, test) = (format!("ts:{}", bm.display()), format!("ts:{}", bm.join("BasicMotions_TEST.ts").display()));
    check_family(&python, &dir.path().join("classes"), &train, &test, &[("minirocket", &[]), ("minirocket-softmax", &[])], false);
    let covid = d.join("Covid3Month");
    let (train, test) = (format!("ts:{}", covid.display()), format!("ts:{}", covid.join("Covid3Month_TEST.ts").display()));
    check_family(&python, &dir.path().join("values"), &train, &test, &[("minirocket", &[])], true);
}

#[test]
fn export_refuses_what_it_cannot_write_in_one_line_and_leaves_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let data = write(dir.path(), "tiny.ts", &tiny_ts(2, 12));
    let spec = format!("ts:{data}");
    let out = dir.path().join("m.onnx");
    let o = out.to_str().unwrap();
    let classical = dir.path().join("rocket");
    ok(&["train", "--data", &spec, "--model", "rocket", "--out", classical.to_str().unwrap()]);
    assert!(fails(&["export", "--model", classical.to_str().unwrap(), "--out", o]).contains("only MiniROCKET of the classical methods"));
    let knn = dir.path().join("knn");
    ok(&["train", "--data", &spec, "--model", "knn-dtw", "--out", knn.to_str().unwrap()]);
    assert!(fails(&["export", "--model", knn.to_str().unwrap(), "--out", o]).contains("only MiniROCKET of the classical methods"));
    let mini = dir.path().join("minirocket");
    ok(&["train", "--data", &spec, "--model", "minirocket", "--out", mini.to_str().unwrap()]);
    assert!(fails(&["export", "--model", mini.to_str().unwrap(), "--format", "safetensors", "--out", o]).contains("is a classical method"));
    // inspect-model: what a folder's graph would hold (nothing written), why one cannot be
    // exported, and what an exported file declares.
    let described: Value = serde_json::from_str(ok(&["inspect-model", mini.to_str().unwrap()]).trim()).unwrap();
    assert_eq!(described["exportable"], true);
    assert_eq!(described["outputs"][0][0], "probabilities");
    assert_eq!(described["outputs"][1][0], "decision");
    assert_eq!(described["inputs"][0][1][0], "batch");
    let refused: Value = serde_json::from_str(ok(&["inspect-model", classical.to_str().unwrap()]).trim()).unwrap();
    assert_eq!(refused["exportable"], false);
    assert!(refused["why"].as_str().unwrap().contains("only MiniROCKET"), "{refused}");
    assert!(!out.exists(), "inspect-model wrote {o}");
    let file = dir.path().join("mini.graph");
    let summary: Value = serde_json::from_str(ok(&["export", "--model", mini.to_str().unwrap(), "--out", file.to_str().unwrap()]).trim()).unwrap();
    let declared: Value = serde_json::from_str(ok(&["inspect-model", file.to_str().unwrap()]).trim()).unwrap();
    assert_eq!(declared["opset"], 17);
    assert_eq!(declared["inputs"], summary["inputs"]);
    assert_eq!(declared["outputs"], summary["outputs"]);
    assert_eq!(declared["metadata"]["touchstone.model"], "minirocket");
    std::fs::remove_file(&file).unwrap();
    let fusion = dir.path().join("fusion");
    ok(&["train", "--data", &spec, "--model", "fusion-late", "--epochs", "1", "--latency-calls", "1", "--out", fusion.to_str().unwrap()]);
    assert!(fails(&["export", "--model", fusion.to_str().unwrap(), "--format", "tflite", "--out", o]).contains("--format `tflite`: expected onnx"));
    assert!(fails(&["export", "--model", fusion.to_str().unwrap(), "--batch", "8", "--out", o]).contains("--batch `8`: expected 1 or dynamic"));
    // A damaged folder: the manifest's checksum no longer matches the weights.
    let haptr = dir.path().join("haptr");
    ok(&["train", "--data", &spec, "--model", "haptr-light", "--epochs", "1", "--latency-calls", "1", "--out", haptr.to_str().unwrap()]);
    let weights = haptr.join("model.bpk");
    let mut bytes = std::fs::read(&weights).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 1;
    std::fs::write(&weights, bytes).unwrap();
    assert!(fails(&["export", "--model", haptr.to_str().unwrap(), "--out", o]).contains("model.bpk"));
    assert!(fails(&["inspect-model", haptr.to_str().unwrap()]).contains("model.bpk"));
    assert!(!out.exists(), "a refused export wrote {o}");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().contains("onnx")).count(), 0);
}
