//! `touchstone sweep`: a grid of cross-validations run in one command, killed half-way and
//! resumed, run as (point, fold) processes, or as the `--list-tasks` lines any scheduler would
//! run followed by `--merge` — the same folds and the same report every way.

use crate::common::*;

fn run_in(dir: &Path, args: &[&str]) -> Output {
    bin().args(args).current_dir(dir).output().unwrap()
}

fn sweep_args<'a>(data: &'a str, out: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut a = vec![
        "sweep",
        "--data",
        data,
        "--model",
        "haptr2-light",
        "--grid",
        "seed=3,4;lr=0.002,0.004",
        "--folds",
        "3",
        "--epochs",
        "2",
        "--latency-calls",
        "5",
        "--out",
        out,
    ];
    a.extend_from_slice(extra);
    a
}

/// Every fold folder of a sweep: (point/fold-K, its weights).
fn fold_weights(out: &Path) -> Vec<(String, Vec<u8>)> {
    let mut w = Vec::new();
    for point in std::fs::read_dir(out).unwrap().map(|e| e.unwrap().path()).filter(|p| p.is_dir()) {
        for k in 1..=3 {
            let f = point.join(format!("fold-{k}/model.bpk"));
            if f.exists() {
                w.push((format!("{}/fold-{k}", point.file_name().unwrap().to_string_lossy()), std::fs::read(f).unwrap()));
            }
        }
    }
    w.sort();
    w
}

#[test]
fn a_sweep_killed_half_way_resumed_run_as_tasks_or_listed_and_merged_equals_one_uninterrupted_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let data = format!("ts:{}?modalities=a:0-1,b:2-2", write(d, "tiny.ts", &tiny_ts(3, 36)));
    let path = |name: &str| d.join(name).display().to_string();
    let (whole, killed, tasks, listed) = (path("whole"), path("killed"), path("tasks"), path("listed"));

    let stdout = ok(&sweep_args(&data, &whole, &[]));
    let reference = json(&Path::new(&whole).join("report.json"));
    let points = reference["points"].as_array().unwrap().clone();
    assert_eq!(points.len(), 4, "2 × 2 grid");
    for p in &points {
        for field in ["params", "mean_accuracy", "sd_accuracy", "mean_acc_min"] {
            assert!(p.get(field).is_some_and(|v| !v.is_null()), "a point lacks `{field}`: {p}");
        }
    }
    // Grid order, the last key fastest; each point's report is its own cv's.
    assert_eq!(points[1]["params"], serde_json::json!({"seed": 3, "lr": 0.004}));
    let first = Path::new(&whole).join(points[0]["name"].as_str().unwrap());
    assert_eq!(points[0]["cv"], json(&first.join("report.json")));
    assert_eq!(json(&first.join("fold-2/fold.json"))["fold"], 2);
    // The ranking is by mean accuracy, and the picture is drawn.
    let ranks: Vec<u64> = points.iter().map(|p| p["rank"].as_u64().unwrap()).collect();
    let best = points.iter().find(|p| p["rank"] == 1).unwrap();
    assert!(points.iter().all(|p| p["mean_accuracy"].as_f64() <= best["mean_accuracy"].as_f64()));
    assert_eq!(
        {
            let mut r = ranks.clone();
            r.sort();
            r
        },
        vec![1, 2, 3, 4]
    );
    assert!(Path::new(&whole).join("ranking.png").exists() && stdout.contains("| rank | point | seed | lr |"), "{stdout}");
    let reference = without_timings(reference);
    let reference_weights = fold_weights(Path::new(&whole));
    assert_eq!(reference_weights.len(), 12);

    // Killed (as `kill -9` would: an abort in the middle of the 7th fold's commit, after six
    // folds committed), then the same command again.
    let aborted = bin().args(sweep_args(&data, &killed, &[])).env("TOUCHSTONE_ABORT_AT_COMMIT_STEP", "13").output().unwrap();
    assert!(!aborted.status.success(), "the sweep was not killed");
    let done = fold_weights(Path::new(&killed)).len();
    assert!((1..12).contains(&done) && !Path::new(&killed).join("report.json").exists(), "{done} folds finished before the kill");
    let resumed = ok(&sweep_args(&data, &killed, &[]));
    assert!(resumed.contains("| rank |"));
    // (point, fold) tasks as processes, two at a time.
    ok(&sweep_args(&data, &tasks, &["--fold-tasks", "--jobs", "2"]));
    // The scheduler's way: every --list-tasks line run by a shell, then --merge.
    let lines = ok(&sweep_args(&data, &listed, &["--list-tasks"]));
    let lines: Vec<&str> = lines.lines().collect();
    assert_eq!(lines.len(), 12, "{lines:?}");
    assert!(lines.iter().all(|l| l.starts_with("touchstone cv ") && l.contains("--fold ")), "{lines:?}");
    let bin_dir = Path::new(env!("CARGO_BIN_EXE_touchstone")).parent().unwrap().display().to_string();
    let shell_path = format!("{bin_dir}:{}", std::env::var("PATH").unwrap_or_default());
    for line in &lines {
        let o = Command::new("sh").args(["-c", line]).env("PATH", &shell_path).env("RAYON_NUM_THREADS", "1").output().unwrap();
        assert!(o.status.success(), "{line}: {}", String::from_utf8_lossy(&o.stderr));
    }
    // Nothing is left to list once every fold is in.
    assert_eq!(ok(&sweep_args(&data, &listed, &["--list-tasks"])), "");
    ok(&sweep_args(&data, &listed, &["--merge"]));

    for other in [&killed, &tasks, &listed] {
        assert_eq!(without_timings(json(&Path::new(other).join("report.json"))), reference, "{other} differs from the uninterrupted sweep");
        assert!(fold_weights(Path::new(other)) == reference_weights, "{other} trained other weights");
    }

    // A finished sweep is not rerun: the same command only merges again (no fold is touched).
    let before =
        std::fs::metadata(Path::new(&whole).join(format!("{}/fold-1/model.bpk", points[0]["name"].as_str().unwrap()))).unwrap().modified().unwrap();
    let again = run(&sweep_args(&data, &whole, &[]));
    assert!(again.status.success() && String::from_utf8_lossy(&again.stderr).contains("0 tasks left"), "{}", String::from_utf8_lossy(&again.stderr));
    let after =
        std::fs::metadata(Path::new(&whole).join(format!("{}/fold-1/model.bpk", points[0]["name"].as_str().unwrap()))).unwrap().modified().unwrap();
    assert_eq!(before, after);
    assert_eq!(without_timings(json(&Path::new(&whole).join("report.json"))), reference);
}

#[test]
fn sweeps_refuse_bad_grids_and_mixed_folders_before_any_training() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let data = format!("ts:{}?modalities=a:0-1,b:2-2", write(d, "tiny.ts", &tiny_ts(3, 36)));
    let out = d.join("s").display().to_string();
    let with_grid = |grid: &'static str| {
        let mut a = sweep_args(&data, &out, &[]);
        let at = a.iter().position(|x| *x == "--grid").unwrap();
        a[at + 1] = grid;
        a
    };
    for (grid, says) in [
        ("sead=1,2", "unknown key `sead`"),
        ("window=1,2", "an option of ts: data (none)"),
        ("folds=2,3", "the sweep's own"),
        ("seed=1,,2", "empty value"),
        ("model=haptr2-light,nosuchnet", "nosuchnet"),
    ] {
        let e = fails(&with_grid(grid));
        assert!(e.contains(says), "{grid}: {e}");
        assert!(!Path::new(&out).join("1-model=haptr2-light/fold-1").exists(), "{grid}: a point trained before the refusal");
    }
    // A sweep's folder is found by any path to it (here relative, from its parent).
    let small = |out: &str| -> Vec<String> {
        [
            "sweep",
            "--data",
            &data,
            "--model",
            "haptr2-light",
            "--grid",
            "seed=1,2",
            "--folds",
            "3",
            "--epochs",
            "2",
            "--latency-calls",
            "5",
            "--out",
            out,
        ]
        .map(str::to_string)
        .to_vec()
    };
    let first = run_in(d, &small("rel").iter().map(String::as_str).collect::<Vec<_>>());
    assert!(first.status.success(), "{}", String::from_utf8_lossy(&first.stderr));
    let again = run(&small(&d.join("rel").display().to_string()).iter().map(String::as_str).collect::<Vec<_>>());
    assert!(again.status.success() && String::from_utf8_lossy(&again.stderr).contains("0 tasks left"), "{}", String::from_utf8_lossy(&again.stderr));
    // A data-spec key goes into the spec (here `select`, which every format takes): one point
    // per modality subset.
    let lines = ok(&with_grid("select=[a,b],a"));
    assert!(lines.contains("| rank |"));
    let r = json(&Path::new(&out).join("report.json"));
    assert_eq!(r["points"][1]["cv"]["data"], format!("{data}&select=a"));
    // The folder now belongs to that grid: other base flags are refused, not mixed in.
    let mut other = with_grid("select=[a,b],a");
    other.extend(["--lr", "0.01"]);
    let e = fails(&other);
    assert!(e.contains("point.json") && e.contains("other options"), "{e}");
    let mut jobs = with_grid("select=a");
    jobs.extend(["--jobs", "2"]);
    assert!(fails(&jobs).contains("needs --fold-tasks"));
}
