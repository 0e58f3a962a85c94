//! `bench` end to end: the contract fields of the fast path beside burn.

use crate::common::*;

#[test]
fn bench_untrained_architecture_json() {
    let dir = tempfile::tempdir().unwrap();
    let j = dir.path().join("b.json");
    ok(&["bench", "--model", "haptr2-light", "--shape", "160x6", "--classes", "8", "--calls", "50", "--json", j.to_str().unwrap()]);
    let b = json(&j);
    assert_eq!(b["params"], 13_268);
    assert!(b["latency_us"]["median"].as_f64().unwrap() > 0.0);
    assert!(b["throughput_per_s"].as_f64().unwrap() > 0.0);
    // The contract: the fast path's figures, and burn's beside them with the same fields.
    assert_eq!(b["path"], "fast");
    for k in ["median", "p99"] {
        assert!(b["burn"]["latency_us"][k].as_f64().unwrap() > 0.0);
    }
    assert!(b["burn"]["throughput_per_s"].as_f64().unwrap() > 0.0);
    assert!(b["latency_ratio"].as_f64().unwrap() > 0.0);
    // The roofline (issue 37's contract): HAPTR2-Light's counted work (the hand count of
    // touchstone-nn's work tests), the multiply-add peak measured in this run, and fractions of
    // it that no run can exceed.
    assert_eq!(b["macs_per_sample"], 3_293_440 + 4_800 + 5_120);
    assert_eq!((b["exps_per_sample"].as_u64(), b["gelus_per_sample"].as_u64()), (Some(205_120), Some(41_280)));
    assert_eq!(b["train_macs_per_sample"].as_u64(), b["macs_per_sample"].as_u64().map(|m| 3 * m));
    let peak = b["peak_gflops"].as_f64().unwrap();
    assert!(peak > 1.0 && b["peak"]["instruction_set"] == b["instruction_set"], "{b}");
    // The roofline: the multiply-adds at the FMA peak plus the exponentials and GELUs at theirs.
    let (roofline, macs_part) = (b["roofline_us"].as_f64().unwrap(), b["roofline_macs_us"].as_f64().unwrap());
    assert!((macs_part - 2.0 * b["macs_per_sample"].as_f64().unwrap() / (peak * 1e3)).abs() < 1e-6 * macs_part, "{b}");
    let rate = |k: &str| b["peak"][k].as_f64().unwrap();
    let transcendental = 1e6 * (205_120.0 / rate("exps_per_s") + 41_280.0 / rate("gelus_per_s"));
    assert!((roofline - macs_part - transcendental).abs() < 1e-6 * roofline, "{b}");
    for k in ["latency", "throughput"] {
        let f = b["peak_fraction"][k].as_f64().unwrap();
        assert!(f > 0.0 && f <= 1.0, "peak_fraction.{k} {f}: a roofline is a lower bound");
    }
    assert!(b["peak_fraction"]["train"].is_null(), "no --train-batch, no training fraction");
    // Training throughput: the engines side by side under `train` (the fast engine's figure is
    // null until it can train).
    ok(&[
        "bench",
        "--model",
        "haptr-light",
        "--shape",
        "40x6",
        "--classes",
        "3",
        "--calls",
        "10",
        "--train-batch",
        "8",
        "--json",
        j.to_str().unwrap(),
    ]);
    let b = json(&j);
    assert!(b["train"]["burn_samples_per_s"].as_f64().unwrap() > 0.0, "{b}");
    assert!(b["train"].as_object().unwrap().contains_key("fast_samples_per_s"), "{b}");
    assert_eq!(b["train"]["batch"], 8);
    let f = b["peak_fraction"]["train"].as_f64().unwrap();
    assert!(f > 0.0 && f <= 1.0, "peak_fraction.train {f}");
    let text = ok(&["bench", "--model", "haptr-light", "--shape", "160x6", "--calls", "20"]);
    assert!(text.contains("ratio"), "{text}");
    assert!(text.contains("12568 params"), "{text}");
    // Every other family has a fast path too, reported with burn's beside it.
    for model in ["tcn-light", "cnn-rnn", "cnn-lstm", "fusion-moe"] {
        ok(&["bench", "--model", model, "--shape", "40x6", "--classes", "3", "--calls", "10", "--json", j.to_str().unwrap()]);
        let b = json(&j);
        assert_eq!(b["path"], "fast", "{model}");
        assert!(b["burn"]["latency_us"]["median"].as_f64().unwrap() > 0.0, "{model}");
        assert!(b["throughput_per_s"].as_f64().unwrap() > 0.0, "{model}");
    }
}

/// `TOUCHSTONE_KERNELS` picks the fast path's kernel set (here the portable one, which every CPU
/// runs) and the roofline's peaks are measured on that set, so its fractions stay lower bounds;
/// a name this CPU cannot run is ignored with one warning line, and the best set runs.
#[test]
fn touchstone_kernels_picks_the_kernel_set_and_warns_once_on_a_set_this_cpu_cannot_run() {
    let dir = tempfile::tempdir().unwrap();
    let j = dir.path().join("b.json");
    let args = ["bench", "--model", "haptr2-light", "--shape", "40x6", "--classes", "3", "--calls", "10", "--json", j.to_str().unwrap()];
    ok(&args);
    let best = json(&j)["instruction_set"].clone();
    let with = |name: &str| {
        let o = bin().env("TOUCHSTONE_KERNELS", name).args(args).output().unwrap();
        assert!(o.status.success(), "TOUCHSTONE_KERNELS={name}: {}", String::from_utf8_lossy(&o.stderr));
        (json(&j), String::from_utf8(o.stderr).unwrap())
    };
    let (b, err) = with("portable");
    assert_eq!((b["instruction_set"].as_str(), b["peak"]["instruction_set"].as_str()), (Some("portable"), Some("portable")), "{b}");
    assert!(!err.contains("warning"), "{err}");
    for k in ["latency", "throughput"] {
        let f = b["peak_fraction"][k].as_f64().unwrap();
        assert!(f > 0.0 && f <= 1.0, "portable peak_fraction.{k} {f}: a roofline is a lower bound");
    }
    let (b, err) = with("neon");
    assert_eq!(b["instruction_set"], best, "an unknown set falls back to the best one");
    let warnings: Vec<&str> = err.lines().filter(|l| l.starts_with("warning: TOUCHSTONE_KERNELS=\"neon\"")).collect();
    assert_eq!(warnings.len(), 1, "one warning line:\n{err}");
    assert!(warnings[0].contains("portable"), "the warning names the sets this CPU runs: {}", warnings[0]);
}
