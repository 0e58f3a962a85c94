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
