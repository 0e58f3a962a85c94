//! `touchstone bench`: speed of a model (fast path beside burn, same run) or a classical method.

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::Instant;
use touchstone_data::timing::time_within;
use touchstone_data::{Dataset, Signal};
use touchstone_models::infer::{latency_with_streams, throughput_with_streams};
use touchstone_models::{AnyModel, ClassicalModel, ModelName};

/// Longest series `--shape` takes (attention is quadratic in it) and most values per sample.
const MAX_STEPS: usize = 4096;
const MAX_VALUES: usize = 10_000_000;
/// Largest `--train-batch`, `--calls` and `--train` (each a count of samples or calls).
const MAX_COUNT: usize = 1_000_000;

fn parse_shape(shape: &str) -> Result<(usize, usize)> {
    let (t, c) = shape
        .split_once('x')
        .and_then(|(a, b)| Some((a.parse::<usize>().ok()?, b.parse::<usize>().ok()?)))
        .filter(|(t, c)| *t > 0 && *c > 0)
        .with_context(|| format!("--shape `{shape}`: expected TxC, e.g. 160x6"))?;
    if t > MAX_STEPS || t.saturating_mul(c) > MAX_VALUES {
        bail!("--shape `{shape}`: at most {MAX_STEPS} steps and {MAX_VALUES} values per sample");
    }
    Ok((t, c))
}

/// The counts `bench` takes, checked before anything is built or timed.
fn check_counts(o: &BenchOptions) -> Result<()> {
    if o.classes < 2 || o.classes > MAX_COUNT {
        bail!("--classes {}: expected 2 to {MAX_COUNT}", o.classes);
    }
    if o.calls == 0 || o.calls > MAX_COUNT {
        bail!("--calls {}: expected 1 to {MAX_COUNT}", o.calls);
    }
    if let Some(b) = o.train_batch.filter(|&b| b == 0 || b > MAX_COUNT) {
        bail!("--train-batch {b}: expected 1 to {MAX_COUNT}");
    }
    if o.train < o.classes || o.train > MAX_COUNT {
        bail!("--train {}: expected {} (one series per class) to {MAX_COUNT}", o.train, o.classes);
    }
    Ok(())
}

/// What `bench` measures.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BenchOptions {
    /// A trained model's folder, or a registered method name (an untrained architecture).
    pub model: String,
    /// `TxC` for an untrained architecture or a classical method.
    pub shape: Option<String>,
    /// Classes of an untrained architecture's output.
    pub classes: usize,
    /// Timed single-sample calls.
    pub calls: usize,
    /// Also write the figures to this JSON file.
    pub json: Option<PathBuf>,
    /// Also measure training throughput at this batch size.
    pub train_batch: Option<usize>,
    /// Classical methods: random training series to fit on.
    pub train: usize,
}

/// `bench`: single-sample latency (median, p99) and batch-256 throughput of the fast path and of
/// burn's forward pass in the same run, optionally training throughput; a classical method is
/// fitted on random series and timed one query at a time. Returns the lines to print; the JSON
/// goes to `o.json`.
pub fn bench(o: &BenchOptions) -> Result<Vec<String>> {
    let (model, shape, classes, calls, json_out, train_batch, train_n) =
        (o.model.as_str(), o.shape.as_deref(), o.classes, o.calls, o.json.clone(), o.train_batch, o.train);
    check_counts(o)?;
    let mut lines = Vec::new();
    let dir = Path::new(model);
    if !dir.is_dir() && crate::methods::is_classical(model) {
        let (t, c) = parse_shape(shape.context("a classical method needs --shape TxC (e.g. 160x6)")?)?;
        return bench_classic(model, t, c, classes, train_n, 7, json_out.as_deref());
    }
    // What the novelty score adds to a prediction of a folder with its exemplar memory: the
    // window's signature and its local outlier factor among the memory windows (median µs, one
    // window).
    let mut memory_distance_us = None;
    let (name, cfg, net, t, c, device, streams, load_ms) = if dir.is_dir() {
        let loading = Instant::now();
        let loaded = AnyModel::load(dir)?;
        let load_ms = loading.elapsed().as_secs_f64() * 1e3;
        let m = match loaded {
            AnyModel::Deep(m) => m,
            AnyModel::Classical(m) => return bench_folder(&m, dir, load_ms, calls, json_out.as_deref()),
        };
        if let (Some(index), Some(memory)) = (m.memory_index(), m.exemplars.as_ref()) {
            let window = &memory.signals[0];
            let lat = touchstone_data::timing::time_calls(calls.clamp(11, 2000), 10, || {
                std::hint::black_box(index.score(std::hint::black_box(window)));
            });
            memory_distance_us = Some((lat.median, index.len()));
        }
        // The network's own input: after the front-end, when the model has one.
        let (t, c) = m.net_input();
        let streams = m.stream_shapes();
        (m.manifest.model.clone(), m.manifest.config.clone(), m.net, t, c, m.device, streams, Some(load_ms))
    } else {
        let name = ModelName::parse(model)?;
        let (t, c) = parse_shape(shape.context("an untrained architecture needs --shape TxC (e.g. 160x6)")?)?;
        // Two equal modalities (e.g. force | torque) when the channels split evenly.
        let mods = if c % 2 == 0 && c >= 2 { vec![(0..c / 2).collect(), (c / 2..c).collect()] } else { vec![(0..c).collect()] };
        let device = touchstone_models::device::inference_device();
        let cfg = name.config(t, c, classes, mods);
        let net = cfg.init(&device);
        (name.as_str().to_string(), cfg, net, t, c, device, Vec::new(), None)
    };
    let params = net.trainable_params();
    let warmup = (calls / 10).max(10);
    // The fast CPU path, beside burn's in the same run.
    let shapes: Vec<(usize, usize)> = std::iter::once((t, c)).chain(streams.iter().copied()).collect();
    let fast = touchstone_models::fast::FastNet::from_classifier(&net).ok();
    let instruction_set = fast.as_ref().map(|f| f.instruction_set());
    let fast_figures = fast.map(|mut f| {
        let lat = touchstone_models::fast::latency(&mut f, &shapes, calls, warmup);
        let thr = touchstone_models::fast::throughput(&f, &shapes, 256, 3);
        (lat, thr)
    });
    // burn: fewer calls when the fast path leads (each takes a millisecond or more).
    let burn_calls = if fast_figures.is_some() { calls.min(1000) } else { calls };
    let burn_lat = latency_with_streams(&net, (t, c), &streams, &device, burn_calls, (burn_calls / 10).max(10));
    let burn_thr = throughput_with_streams(&net, (t, c), &streams, &device, 256, 3);
    let (lat, thr, path) = match fast_figures {
        Some((l, th)) => (l, th, "fast"),
        None => (burn_lat, burn_thr, "burn"),
    };
    lines.push(format!("model        {name} ({t}x{c}, {params} params, {} thread(s))", rayon::current_num_threads()));
    // The exemplar memory's file, beside the model files `folder_bytes` counts.
    let memory_bytes = std::fs::metadata(dir.join(touchstone_models::adapt::EXEMPLARS)).ok().map(|m| m.len());
    if let Some(ms) = load_ms {
        let memory = memory_bytes.map(|b| format!(" + {b} bytes of exemplar memory"));
        lines.push(format!("folder       {} bytes{}, loaded (checked and decoded) in {ms:.1} ms", folder_bytes(dir), memory.unwrap_or_default()));
    }
    lines.push(format!(
        "latency      median {:.1} µs, p99 {:.1} µs (1 sample, {calls} calls, {path} path{})",
        lat.median,
        lat.p99,
        instruction_set.map(|k| format!(", {k} kernels")).unwrap_or_default()
    ));
    lines.push(format!("throughput   {thr:.0} samples/s (batch 256, {path} path)"));
    if let Some((us, windows)) = memory_distance_us {
        lines.push(format!("novelty      + median {us:.1} µs per prediction for the exemplar memory's score ({windows} windows)"));
    }
    if path == "fast" {
        lines.push(format!(
            "burn         median {:.1} µs, p99 {:.1} µs ({burn_calls} calls), {burn_thr:.0} samples/s (batch 256)",
            burn_lat.median, burn_lat.p99
        ));
        lines.push(format!("ratio        {:.1}x lower median latency, {:.1}x throughput", burn_lat.median / lat.median, thr / burn_thr));
    }
    let train_thr = train_batch.map(|b| {
        let burn = touchstone_models::train::step_throughput(&cfg, b, 10, 42);
        let fast = touchstone_models::fast::train::step_throughput(&cfg, b, 10, 42);
        let what = format!("batch {b}: forward + backward + AdamW step, dropout on");
        match fast {
            Some(f) => lines.push(format!("training     {f:.0} samples/s (fast engine, {what}); burn {burn:.0} samples/s, {:.1}x", f / burn)),
            None => lines.push(format!("training     {burn:.0} samples/s (burn, {what}; the fast engine covers HAPTR and HAPTR2)")),
        }
        (burn, fast)
    });
    // The roofline: the counted work at this core's peak rates, measured now (fast path only:
    // burn's forward is not what a deployment runs).
    let roofline = (path == "fast").then(|| cfg.work()).flatten().map(|work| {
        let peak = touchstone_models::fast::peak::peak_rates();
        let train = work.training();
        let one = peak.roofline_us(work.macs, work.exps, work.gelus);
        let one_train = peak.roofline_us(train.macs, train.exps, train.gelus);
        let fraction = json!({
            "latency": one / lat.median,
            "throughput": one * thr / 1e6,
            // Against the engine a training of this model takes (burn where the fast one does not cover it).
            "train": train_thr.map(|(burn, fast)| one_train * fast.unwrap_or(burn) / 1e6),
        });
        lines.push(format!(
            "roofline     {one:.1} µs per sample: {:.2} M multiply-adds at {:.1} GFLOP/s ({:.1} µs), {} exp at {:.2} G/s and {} GELU at {:.2} G/s ({:.1} µs) ({} peak, this run); latency {:.0} %, throughput {:.0} % of it{}",
            work.macs as f64 / 1e6,
            peak.peak_gflops(),
            peak.macs_us(work.macs),
            work.exps,
            peak.exps_per_s / 1e9,
            work.gelus,
            peak.gelus_per_s / 1e9,
            peak.transcendental_us(work.exps, work.gelus),
            peak.instruction_set,
            100.0 * one / lat.median,
            100.0 * one * thr / 1e6,
            fraction["train"].as_f64().map(|f| format!(", training {:.0} % ({one_train:.1} µs per sample)", 100.0 * f)).unwrap_or_default(),
        ));
        json!({
            "macs_per_sample": work.macs,
            "exps_per_sample": work.exps,
            "gelus_per_sample": work.gelus,
            "train_macs_per_sample": train.macs,
            "train_exps_per_sample": train.exps,
            "train_gelus_per_sample": train.gelus,
            "peak_gflops": peak.peak_gflops(),
            "peak": peak,
            "roofline_us": one,
            "roofline_macs_us": peak.macs_us(work.macs),
            "roofline_train_us": one_train,
            "peak_fraction": fraction,
        })
    });
    if let Some(p) = json_out {
        let mut v = json!({
            "model": name,
            "shape": [t, c],
            "params": params,
            "threads": rayon::current_num_threads(),
            "latency_us": { "median": lat.median, "p99": lat.p99 },
            "throughput_per_s": thr,
            "path": path,
            "instruction_set": instruction_set,
            "burn": { "latency_us": { "median": burn_lat.median, "p99": burn_lat.p99 }, "throughput_per_s": burn_thr, "calls": burn_calls },
            "latency_ratio": burn_lat.median / lat.median,
            "throughput_ratio": thr / burn_thr,
            "calls": calls,
            "load_ms": load_ms,
            "folder_bytes": load_ms.map(|_| folder_bytes(dir)),
            // A folder with its exemplar memory: what the novelty score's memory scan adds
            // to each prediction beside `latency_us` (median µs) and the windows it scans.
            "memory_distance_us": memory_distance_us.map(|(us, _)| us),
            "memory_windows": memory_distance_us.map(|(_, n)| n),
            // The memory's file, beside `folder_bytes` (what predicting needs).
            "memory_bytes": memory_bytes,
            // The engine a training of this model takes by default.
            "train_samples_per_s": train_thr.map(|(burn, fast)| fast.unwrap_or(burn)),
            "train_batch": train_batch,
            // The training-engine comparison (issue contract); `fast_samples_per_s` is null
            // for a model the fast engine does not cover.
            "train": train_thr.map(|(burn, fast)| json!({ "burn_samples_per_s": burn, "fast_samples_per_s": fast, "batch": train_batch })),
        });
        // The roofline's fields at the top level (null where the fast path or the count is missing).
        for key in [
            "macs_per_sample",
            "exps_per_sample",
            "gelus_per_sample",
            "train_macs_per_sample",
            "train_exps_per_sample",
            "train_gelus_per_sample",
            "peak_gflops",
            "peak",
            "roofline_us",
            "roofline_macs_us",
            "roofline_train_us",
            "peak_fraction",
        ] {
            v[key] = roofline.as_ref().map(|r| r[key].clone()).unwrap_or(serde_json::Value::Null);
        }
        touchstone_data::io::write_json_atomic(&p, &v)?;
    }
    Ok(lines)
}

/// A classical model folder in `touchstone bench --model DIR`: single-sample latency of a raw
/// window of the training length (standardiser included, as `predict` runs it) and batch-256
/// throughput.
fn bench_folder(m: &ClassicalModel, dir: &Path, load_ms: f64, calls: usize, json_out: Option<&Path>) -> Result<Vec<String>> {
    let (name, t, c) = (&m.manifest.model, m.manifest.seq_len, m.manifest.channel_names.len());
    let lat = m.latency(calls, (calls / 10).max(10));
    let thr = m.throughput(256, 3);
    let folder_bytes = folder_bytes(dir);
    let lines = vec![
        format!("model        {name} ({t}x{c}, {} params, {} thread(s))", m.manifest.params, rayon::current_num_threads()),
        format!("folder       {folder_bytes} bytes, loaded (checked and decoded) in {load_ms:.1} ms"),
        format!("latency      median {:.1} µs, p99 {:.1} µs (1 sample, {calls} calls, classical)", lat.median, lat.p99),
        format!("throughput   {thr:.0} samples/s (batch 256)"),
    ];
    if let Some(p) = json_out {
        let v = json!({
            "model": name, "shape": [t, c], "params": m.manifest.params, "threads": rayon::current_num_threads(),
            "latency_us": { "median": lat.median, "p99": lat.p99 }, "throughput_per_s": thr, "path": "classical", "calls": calls,
            "load_ms": load_ms, "folder_bytes": folder_bytes,
        });
        touchstone_data::io::write_json_atomic(p, &v)?;
    }
    Ok(lines)
}

/// Bytes of the model folder's own files (`model.json` and the weights or state).
fn folder_bytes(dir: &Path) -> u64 {
    ["model.json", "model.bpk", "model.safetensors"].iter().filter_map(|f| std::fs::metadata(dir.join(f)).ok()).map(|m| m.len()).sum()
}

/// Classical methods in `touchstone bench`: fitted on `train_n` random series of the given shape
/// (the PUTany setting: 3443 × 160 × 6, 8 classes), then timed one query at a time.
fn bench_classic(name: &str, t: usize, c: usize, classes: usize, train_n: usize, seed: u64, json_out: Option<&Path>) -> Result<Vec<String>> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut normal = || touchstone_data::degrade::standard_normal(&mut rng) as f32;
    let samples: Vec<touchstone_data::Sample> = (0..train_n)
        .map(|i| touchstone_data::Sample {
            signal: Signal::new((0..t * c).map(|_| normal()).collect(), c),
            target: touchstone_data::Target::Class(i % classes),
            group: None,
            partition: None,
            streams: Vec::new(),
        })
        .collect();
    let ds = Dataset {
        name: "random".into(),
        samples,
        channel_names: (0..c).map(|i| format!("ch_{i}")).collect(),
        modalities: vec![],
        class_names: (0..classes).map(|k| k.to_string()).collect(),
        task: touchstone_data::TaskKind::Classification,
        streams: Vec::new(),
        rate_hz: None,
    };
    let t0 = Instant::now();
    let model = crate::methods::lookup(name)?.fit_classes(&ds, "random", seed, false, None)?;
    let fit_s = t0.elapsed().as_secs_f64();
    let mut qrng = rand_chacha::ChaCha8Rng::seed_from_u64(seed + 1);
    let query = Signal::new((0..t * c).map(|_| qrng.random_range(-2.0f32..2.0)).collect(), c);
    let one = std::slice::from_ref(&query);
    let lat = time_within(2.0, 20, 1000, || model.predict(one).map(drop))?;
    let line = format!(
        "{name} ({train_n} training series of {t}x{c}): fit {fit_s:.2} s, single-query latency median {:.2} ms, p99 {:.2} ms, {} params",
        lat.median / 1e3,
        lat.p99 / 1e3,
        model.n_params()
    );
    if let Some(p) = json_out {
        touchstone_data::io::write_json_atomic(
            p,
            &serde_json::json!({
                "model": name, "shape": [t, c], "train_series": train_n, "fit_s": fit_s,
                "latency_us": {"median": lat.median, "p99": lat.p99}, "params": model.n_params(),
            }),
        )?;
    }
    Ok(vec![line])
}
