//! Helpers shared by the end-to-end test modules.

pub use serde_json::Value;
pub use std::path::{Path, PathBuf};
pub use std::process::{Command, Output};

pub fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_touchstone"));
    c.env("RAYON_NUM_THREADS", "1");
    c
}

pub fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("run touchstone")
}

pub fn ok(args: &[&str]) -> String {
    let o = run(args);
    assert!(o.status.success(), "touchstone {args:?} failed:\n{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

/// Runs a command that must fail; returns its one-line error.
pub fn fails(args: &[&str]) -> String {
    let o = run(args);
    assert!(!o.status.success(), "touchstone {args:?} should fail");
    let err = String::from_utf8(o.stderr).unwrap();
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(lines.len(), 1, "one error line, got:\n{err}");
    assert!(!err.contains("panicked"), "no panic:\n{err}");
    lines[0].to_string()
}

/// `train`s a HAPTR-Light for 2 epochs (one latency call) on `spec` into `out`, with `extra`
/// flags before `--out`: the quick model the novelty and adapt tests start from.
pub fn train_light(spec: &str, out: &str, extra: &[&str]) -> String {
    let mut args = vec!["train", "--data", spec, "--model", "haptr-light", "--epochs", "2", "--latency-calls", "1"];
    args.extend_from_slice(extra);
    args.extend_from_slice(&["--out", out]);
    ok(&args)
}

pub fn json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))).unwrap()
}

/// The Python of `.ci/run`'s `.venv-ci` (or `TOUCHSTONE_PYTHON`) when it imports every one of
/// `modules` (readers that are not ours: `mcap`, `onnx`, `onnxruntime`). Required in CI; skipped
/// with a notice elsewhere.
pub fn python_with(modules: &[&str]) -> Option<PathBuf> {
    let p = std::env::var_os("TOUCHSTONE_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../.venv-ci/bin/python"));
    let import = format!("import {}", modules.join(", "));
    let ok = Command::new(&p).args(["-c", &import]).output().is_ok_and(|o| o.status.success());
    if ok {
        return Some(p);
    }
    if std::env::var_os("CI").is_some() {
        panic!("{} cannot `{import}` (.ci/run makes .venv-ci with them)", p.display());
    }
    eprintln!("NOTICE: skipping: no Python that can `{import}` at {}", p.display());
    None
}

pub fn shared() -> Option<PathBuf> {
    touchstone_data::shared::data_dir()
}

pub fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

/// A UEA `.ts` file with only the series of the classes `keep` (and the `@classLabel` line
/// listing only them): BasicMotions without one activity, or that activity alone.
pub fn only_classes(src: &Path, keep: &[&str]) -> String {
    let text = std::fs::read_to_string(src).unwrap();
    let mut out = String::new();
    let mut data = false;
    for line in text.lines() {
        if line.starts_with("@classLabel") {
            let kept: Vec<&str> = line.split_whitespace().enumerate().filter(|(i, w)| *i < 2 || keep.contains(w)).map(|(_, w)| w).collect();
            out += &(kept.join(" ") + "\n");
        } else if data && !line.trim().is_empty() && !keep.contains(&line.rsplit(':').next().unwrap_or("")) {
            continue;
        } else {
            out += &(line.to_string() + "\n");
        }
        data |= line.starts_with("@data");
    }
    out
}

/// A small two-class `.ts` problem: class b has a bump in its second half.
pub fn tiny_ts(dims: usize, n: usize) -> String {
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

/// A univariate regression `.ts` problem: the target is the series' level (plus a ramp).
pub fn level_ts(n: usize) -> String {
    let mut s = String::from("@problemName level\n@univariate true\n@targetlabel true\n@data\n");
    for i in 0..n {
        let level = (i * 37 % 100) as f32 / 10.0;
        let series: Vec<String> = (0..24).map(|t| format!("{:.3}", level + ((t * 5 + i) % 7) as f32 * 0.05)).collect();
        s += &format!("{}:{level:.3}\n", series.join(","));
    }
    s
}

/// Trains (or reads) a BiGS V2 slip model; `None` (with a notice) outside CI without ../shared.
pub fn bigs_spec() -> Option<String> {
    shared().map(|d| format!("bigs2:{}?label=slipped", d.join("bigs_v2").display()))
}

/// A generated multi-label set: label `a` = a bump in modality one, `b` = a bump in modality
/// two, `c` = modality one's level is raised; each present with probability about 0.4.
pub fn multilabel_npz(dir: &Path) -> String {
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

/// A report with its timings (latency, throughput, wall time) removed, at every depth: what two
/// runs of the same work must agree on.
pub fn without_timings(mut v: Value) -> Value {
    match &mut v {
        Value::Object(m) => {
            for k in ["latency_us", "samples_per_s", "train_s"] {
                m.remove(k);
            }
            for (_, x) in m.iter_mut() {
                *x = without_timings(x.take());
            }
        }
        Value::Array(a) => {
            for x in a.iter_mut() {
                *x = without_timings(x.take());
            }
        }
        _ => {}
    }
    v
}

/// An npz set of 150 samples in `d`: a 10 × 2 noise series beside a 12 × 12 grey PNG per sample
/// (`cam`), three classes told apart only by where a bright square sits in the image. Returns
/// its data spec.
pub fn image_npz(d: &Path) -> String {
    use ndarray::Array3;
    use touchstone_data::formats::npz::{self, Manifest, ManifestImages, WriteTargets};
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
    npz::write(d, &x, WriteTargets::Classes(&y), None, &manifest).unwrap();
    format!("npz:{}", d.display())
}
