//! The SLURM scripts of docs/scale-out.md (the files in docs/scale-out/, which the page shows
//! verbatim) run for real: a single-node SLURM cluster (Debian's slurm-wlm and munge) started by
//! scripts/slurm-local.sh inside a private network namespace with only loopback addresses
//! (scripts/in-netns.sh). The `sbatch --array` + `--dependency=afterok` merge gives the report
//! and the fold models of one sequential `cv`, and a sweep's `--list-tasks` array with its
//! merge gives the report of one sequential `sweep`.

use crate::common::*;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Whether this machine has SLURM and munge. CI installs them (.ci/run), so there a missing one
/// is a failure; elsewhere the test is skipped with a notice.
fn slurm_installed() -> bool {
    let missing: Vec<&str> = ["sbatch", "squeue", "slurmctld", "slurmd", "munged"]
        .into_iter()
        .filter(|t| !Command::new("sh").args(["-c", &format!("command -v {t}")]).output().is_ok_and(|o| o.status.success()))
        .collect();
    if missing.is_empty() {
        return true;
    }
    if std::env::var_os("CI").is_some() {
        panic!("{} missing: .ci/run installs slurm-wlm and munge", missing.join(", "));
    }
    eprintln!("NOTICE: skipping the SLURM test: {} missing (apt-get install slurm-wlm munge)", missing.join(", "));
    false
}

const FLAGS: &str = "--epochs 2 --latency-calls 5";
const GRID: &str = "seed=1,2;lr=0.002,0.004";

#[test]
fn the_docs_slurm_array_and_sweep_scripts_give_the_sequential_reports() {
    let docs = std::fs::read_to_string(repo().join("docs/scale-out.md")).unwrap();
    for (script, fence) in [("cv-array.sh", "bash"), ("cv-submit.sh", "bash"), ("sweep-array.sh", "bash"), ("cv_ray.py", "python")] {
        let text = std::fs::read_to_string(repo().join("docs/scale-out").join(script)).unwrap();
        assert!(docs.contains(&format!("```{fence}\n{text}```")), "docs/scale-out.md does not show docs/scale-out/{script} as it is");
    }
    if !slurm_installed() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let data = format!("ts:{}?modalities=a:0-1,b:2-2", write(d, "tiny.ts", &tiny_ts(3, 36)));
    let flags: Vec<&str> = FLAGS.split(' ').collect();
    // The sequential references, with the scripts' settings.
    let mut cv = vec!["cv", "--data", &data, "--model", "haptr2-light", "--folds", "5", "--seed", "42", "--out"];
    let seq = d.join("seq").display().to_string();
    cv.push(&seq);
    cv.extend(&flags);
    ok(&cv);
    let sweep_seq = d.join("sweep-seq").display().to_string();
    let mut sweep = vec!["sweep", "--data", &data, "--model", "haptr2-light", "--folds", "5", "--out", &sweep_seq, "--grid", GRID];
    sweep.extend(&flags);
    ok(&sweep);

    // Both submissions, then wait until the queue is empty (a merge whose dependency can never
    // be met, because a task failed, ends the wait too).
    let scripts = repo().join("docs/scale-out").canonicalize().unwrap();
    let session = format!(
        r#"set -euo pipefail
OUT=cv {scripts}/cv-submit.sh
OUT=sweep {scripts}/sweep-array.sh
for _ in $(seq 1200); do
    queue=$(squeue -h -o '%i %T %r')
    [[ -z $queue ]] && break
    if grep -q DependencyNeverSatisfied <<<"$queue"; then echo "a task failed: $queue" >&2; break; fi
    sleep 0.2
done
[[ -z $(squeue -h) ]] || {{ squeue >&2; exit 1; }}
"#,
        scripts = scripts.display()
    );
    let bin_dir = Path::new(env!("CARGO_BIN_EXE_touchstone")).parent().unwrap().display().to_string();
    let o = Command::new("timeout")
        .args(["300"])
        .arg(repo().join("scripts/in-netns.sh"))
        .arg(repo().join("scripts/slurm-local.sh"))
        .args(["bash", "-c", &session])
        .current_dir(d)
        .env("PATH", format!("{bin_dir}:{}", std::env::var("PATH").unwrap_or_default()))
        .env("RAYON_NUM_THREADS", "1")
        .env("DATA", &data)
        .env("CV_FLAGS", FLAGS)
        .env("GRID", GRID)
        .output()
        .unwrap();
    let logs = || {
        let mut all = String::new();
        for e in std::fs::read_dir(d.join("logs")).into_iter().flatten().flatten() {
            all += &format!("--- {}\n{}", e.path().display(), std::fs::read_to_string(e.path()).unwrap_or_default());
        }
        all
    };
    assert!(o.status.success(), "the SLURM session failed:\n{}\n{}", String::from_utf8_lossy(&o.stderr), logs());

    // Five array tasks and the merge ran as jobs; their report is the sequential one.
    let reference = without_timings(json(&Path::new(&seq).join("report.json")));
    let merged = d.join("cv/report.json");
    assert!(merged.exists(), "the merge job wrote no report:\n{}", logs());
    assert_eq!(without_timings(json(&merged)), reference);
    for k in 1..=5 {
        let weights = |root: &Path| std::fs::read(root.join(format!("fold-{k}/model.bpk"))).unwrap();
        assert!(weights(&d.join("cv")) == weights(Path::new(&seq)), "fold {k} trained other weights under SLURM");
        assert!(d.join(format!("logs/terrain-cv-{k}.out")).exists(), "array task {k} left no log");
    }
    // The sweep's 4 points × 5 folds as one array, then its merge.
    assert_eq!(std::fs::read_to_string(d.join("sweep.tasks")).unwrap().lines().count(), 20);
    assert_eq!(without_timings(json(&d.join("sweep/report.json"))), without_timings(json(&Path::new(&sweep_seq).join("report.json"))));
}
