//! `cv --jobs N`, `cv --fold K` and `cv --merge DIR`: folds trained concurrently, one at a time in
//! separate processes (a SLURM array), or all in one run give the same folds and the same
//! aggregate report.

use crate::common::*;
use std::path::Path;

/// A report without what a run measures: latencies and training speed and time.
fn cv_args<'a>(data: &'a str, out: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut a =
        vec!["cv", "--data", data, "--model", "haptr2-light", "--folds", "3", "--epochs", "2", "--seed", "3", "--latency-calls", "5", "--out", out];
    a.extend_from_slice(extra);
    a
}

#[test]
fn concurrent_single_and_merged_folds_equal_one_sequential_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let data = format!("ts:{}?modalities=a:0-1,b:2-2", write(d, "tiny.ts", &tiny_ts(3, 36)));
    let path = |name: &str| d.join(name).display().to_string();
    let (seq, par, split) = (path("seq"), path("par"), path("split"));
    ok(&cv_args(&data, &seq, &[]));
    ok(&cv_args(&data, &par, &["--jobs", "2", "--threads", "1"]));
    // The SLURM-array way: each fold in its own process, all at once (they share the folder's
    // lock), then a merge.
    let tasks: Vec<_> = (1..=3)
        .map(|k| {
            let k = k.to_string();
            bin()
                .args(cv_args(&data, &split, &["--fold", &k]))
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for t in tasks {
        let out = t.wait_with_output().unwrap();
        assert!(out.status.success(), "fold task failed: {}", String::from_utf8_lossy(&out.stderr));
    }
    assert!(!Path::new(&split).join("report.json").exists(), "a fold task wrote the aggregate");
    // `--merge DIR` names the folder without `--out` (the contract's form).
    let mut merge = cv_args(&data, &split, &["--merge", &split]);
    let at = merge.iter().position(|a| *a == "--out").unwrap();
    merge.drain(at..at + 2);
    ok(&merge);

    let reference = without_timings(json(&Path::new(&seq).join("report.json")));
    assert!(reference["mean_accuracy"].is_number() && reference["folds"].as_array().unwrap().len() == 3);
    for other in [&par, &split] {
        assert_eq!(without_timings(json(&Path::new(other).join("report.json"))), reference, "{other} differs from the sequential run");
        for k in 1..=3 {
            let weights = |root: &str| std::fs::read(Path::new(root).join(format!("fold-{k}/model.bpk"))).unwrap();
            assert!(weights(other) == weights(&seq), "fold {k} of {other} trained other weights");
            assert_eq!(json(&Path::new(other).join(format!("fold-{k}/fold.json"))), json(&Path::new(&seq).join(format!("fold-{k}/fold.json"))));
        }
    }
    // The latencies were measured (and merged as a median), not lost.
    assert!(json(&Path::new(&split).join("report.json"))["latency_us"]["median"].as_f64().unwrap() > 0.0);

    // A merge checks that the folds are this command's folds, and that all have finished.
    let e = fails(&cv_args(&data, &split, &["--merge", "--lr", "0.01"]));
    assert!(e.contains("fold-1/fold.json") && e.contains("train.lr"), "{e}");
    std::fs::remove_file(Path::new(&split).join("fold-2/report.json")).unwrap();
    let e = fails(&cv_args(&data, &split, &["--merge"]));
    assert!(e.contains("fold-2/report.json") && e.contains("fold 2 has not finished"), "{e}");
    // Bad fold numbers and contradictory flags are refused before any work.
    assert!(fails(&cv_args(&data, &split, &["--fold", "4"])).contains("--fold 4: expected a fold from 1 to --folds 3"));
    assert!(fails(&cv_args(&data, &split, &["--fold", "0"])).contains("--fold 0"));
    assert!(fails(&cv_args(&data, &split, &["--jobs", "0"])).contains("--jobs 0"));
    assert!(fails(&cv_args(&data, &split, &["--fold", "1", "--merge"])).contains("cannot be used with"));
    let e = fails(&cv_args(&data, &split, &["--merge", &seq]));
    assert!(e.contains("two folders for one cv"), "{e}");
    merge.truncate(merge.len() - 2);
    assert!(fails(&merge).contains("--out DIR is required"));
}
