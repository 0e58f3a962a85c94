//! Every registered method name trains through `compare` on a tiny set of the targets it learns.

use std::fmt::Write;
use touchstone_eval::compare::{run, CompareOptions};
use touchstone_eval::methods::{names, METHODS};

/// A `.ts` set of `n` two-channel series of `t` steps: class `b` (or a larger target) has a
/// larger second channel, so every method can learn it.
fn tiny_ts(dir: &std::path::Path, regression: bool) -> String {
    tiny_ts_of(dir, regression, 24)
}

fn tiny_ts_of(dir: &std::path::Path, regression: bool, t: usize) -> String {
    let n = 24;
    let mut s = String::from(if regression { "@targetLabel true\n@data\n" } else { "@classLabel true a b\n@data\n" });
    for i in 0..n {
        let k = i % 2;
        let ch0: Vec<String> = (0..t).map(|j| format!("{:.3}", ((i + j) as f64 * 0.7).sin())).collect();
        let ch1: Vec<String> = (0..t).map(|j| format!("{:.3}", k as f64 * 2.0 + (j as f64 * 0.3).cos() + i as f64 * 0.01)).collect();
        let target = if regression { format!("{:.2}", 1.0 + k as f64 + i as f64 * 0.01) } else { ["a", "b"][k].to_string() };
        writeln!(s, "{}:{}:{target}", ch0.join(","), ch1.join(",")).unwrap();
    }
    let p = dir.join(if regression { "values.ts" } else { "classes.ts" });
    std::fs::write(&p, s).unwrap();
    format!("ts:{}?modalities=a:0-0,b:1-1", p.display())
}

#[test]
fn every_registered_name_trains_through_compare() {
    let dir = tempfile::tempdir().unwrap();
    for regression in [false, true] {
        let data = tiny_ts(dir.path(), regression);
        let methods: Vec<String> = names(|m| if regression { m.values } else { m.classes }).into_iter().map(String::from).collect();
        let out = dir.path().join(if regression { "values" } else { "classes" });
        let opts = CompareOptions { data, methods: methods.clone(), folds: None, seed: 3, raw: false, epochs: Some(2), out: out.clone() };
        let report = serde_json::to_value(run(&opts).unwrap()).unwrap();
        let rows = report["methods"].as_array().unwrap();
        assert_eq!(rows.iter().map(|r| r["name"].as_str().unwrap().to_string()).collect::<Vec<_>>(), methods);
        for r in rows {
            let figure = if regression { r["rmse"].as_f64().unwrap() } else { r["accuracy"].as_f64().unwrap() };
            assert!(figure.is_finite() && figure >= 0.0, "{}: {figure}", r["name"]);
            if !regression {
                assert!(figure <= 1.0);
            }
        }
        assert!(out.join("report.json").exists() && out.join("report.md").exists());
    }
    // Between the two kinds, every registered name ran.
    assert!(METHODS.iter().all(|m| m.classes || m.values));
}

#[test]
fn a_window_shorter_than_a_spectrogram_frame_is_refused_before_any_training() {
    let dir = tempfile::tempdir().unwrap();
    let data = tiny_ts_of(dir.path(), false, 16);
    let out = dir.path().join("short");
    let opts =
        CompareOptions { data, methods: vec!["rocket".into(), "cnn-spectrogram".into()], folds: None, seed: 3, raw: false, epochs: Some(2), out };
    let e = run(&opts).unwrap_err().to_string();
    assert!(e.contains("--methods cnn-spectrogram") && e.contains("16 time steps") && e.contains("frame of 20"), "{e}");
}

/// The README's model table is the registry's, verbatim (regenerate it by pasting
/// `touchstone_eval::methods::markdown_table()` between the markers).
#[test]
fn readme_lists_the_registry() {
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../README.md")).unwrap();
    let (a, b) = (readme.find("<!-- methods:begin -->\n").unwrap() + 23, readme.find("<!-- methods:end -->").unwrap());
    assert_eq!(&readme[a..b], touchstone_eval::methods::markdown_table(), "README's model table differs from the registry");
}
