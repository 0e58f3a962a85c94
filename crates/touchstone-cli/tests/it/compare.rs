//! `compare` end to end: the contract table on classes and on a real-valued target.

use crate::common::*;

#[test]
fn compare_writes_the_contract_table_on_basic_motions() {
    let Some(d) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cmp");
    let data = format!("ts:{}", d.join("BasicMotions").display());
    // Raw inputs, as the published figures; by default the classical methods are standardised.
    ok(&["compare", "--data", &data, "--methods", "minirocket,1nn-dtw", "--raw", "--out", out.to_str().unwrap()]);
    let r = json(&out.join("report.json"));
    assert_eq!(r["classical_inputs"], "raw");
    let methods = r["methods"].as_array().unwrap();
    assert_eq!(methods.iter().map(|m| m["name"].as_str().unwrap()).collect::<Vec<_>>(), ["minirocket", "1nn-dtw"]);
    for m in methods {
        for f in ["accuracy", "acc_min", "params", "train_s"] {
            assert!(m[f].is_number(), "{}: `{f}` missing", m["name"]);
        }
        assert!(m["latency_us"]["median"].as_f64().unwrap() > 0.0 && m["latency_us"]["p99"].is_number());
    }
    // BasicMotions' own split: 1-NN DTW_D is 0.975 (published), MiniROCKET reaches the floor.
    assert_eq!(methods[1]["accuracy"].as_f64().unwrap(), 0.975);
    assert!(methods[0]["accuracy"].as_f64().unwrap() >= 0.975);
    for f in ["report.md", "accuracy_latency.png", "accuracy_params.png"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let e = fails(&["compare", "--data", &data, "--methods", "rocket,bogus", "--out", out.to_str().unwrap()]);
    assert!(e.contains("unknown method `bogus`"), "{e}");
}

#[test]
fn compare_on_a_real_valued_target_reports_rmse_mae_mape() {
    let Some(d) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cmp");
    let data = format!("ts:{}", d.join("Covid3Month").display());
    ok(&["compare", "--data", &data, "--methods", "minirocket,1nn-dtw", "--raw", "--out", out.to_str().unwrap()]);
    let r = json(&out.join("report.json"));
    assert_eq!(r["task"], "regression");
    for m in r["methods"].as_array().unwrap() {
        for f in ["rmse", "mae", "mape", "params", "train_s"] {
            assert!(m[f].is_number(), "{}: `{f}` missing", m["name"]);
        }
    }
    // 1-NN DTW on the default split: published RMSE 0.0522.
    assert!((r["methods"][1]["rmse"].as_f64().unwrap() - 0.0522).abs() < 0.004);
    let e = fails(&["compare", "--data", &data, "--methods", "haptr2-light", "--out", out.to_str().unwrap()]);
    assert!(e.contains("for a real-valued target"), "{e}");
}
