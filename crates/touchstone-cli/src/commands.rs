//! One function per subcommand: clap's arguments → the experiment's options → one library call
//! → print. The work lives in `touchstone-eval` and the crates below it.

use crate::TrainArgs;
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use std::time::Instant;
use touchstone_eval::protocol::{self, TrainOptions};

impl TrainArgs {
    /// `--out` (clap requires it everywhere but in `cv`, whose folder `cv_folder` settles).
    pub fn out_dir(&self) -> &Path {
        self.out.as_deref().unwrap_or(Path::new(""))
    }

    pub fn options(&self) -> TrainOptions {
        TrainOptions {
            data: self.data.clone(),
            model: self.model.clone(),
            out: self.out_dir().to_path_buf(),
            epochs: self.epochs,
            seed: self.seed,
            batch_size: self.batch_size,
            lr: self.lr,
            patience: self.patience,
            no_class_weights: self.no_class_weights,
            no_resume: self.no_resume,
            dropout: self.dropout,
            weight_decay: self.weight_decay,
            augment: self.augment.clone(),
            loss: self.loss.clone(),
            engine: Some(self.engine.clone()),
            features: self.features.clone(),
            keep_epoch: Some(self.keep_epoch.clone()),
            leading_modality: self.leading_modality.clone(),
            latency_calls: self.latency_calls,
            max_memory_gib: self.max_memory_gib,
            show_progress: std::io::IsTerminal::is_terminal(&std::io::stderr()),
        }
    }
}

fn report_in(dir: &Path) -> String {
    format!("report in {}", dir.join("report.json").display())
}

pub fn inspect(spec: &str) -> Result<()> {
    for line in touchstone_eval::inspect::inspect(spec)? {
        say!("{line}");
    }
    Ok(())
}

pub fn train(a: &TrainArgs, holdout: f64) -> Result<()> {
    let r = protocol::train(&a.options(), holdout)?;
    say!("{}: {}; {}", a.model, r.summary_line(), report_in(a.out_dir()));
    Ok(())
}

pub fn eval(model_dir: &Path, data: &str, split: &str, out: Option<PathBuf>, latency_calls: usize, crop_longer: bool) -> Result<()> {
    let out = out.unwrap_or_else(|| model_dir.join(format!("eval-{split}")));
    let r = protocol::eval(model_dir, data, split, &out, latency_calls, crop_longer)?;
    say!("{} on {data} ({split}): {}; {}", model_dir.display(), r.summary_line(), report_in(&out));
    Ok(())
}

pub fn cv(a: &TrainArgs, folds: usize, jobs: usize, fold: Option<usize>, merge: Option<Option<PathBuf>>) -> Result<()> {
    let t0 = Instant::now();
    let a = &cv_folder(a, merge.as_ref().and_then(|m| m.as_deref()))?;
    let how = match (fold, merge) {
        (Some(k), _) => protocol::CvRun::Fold(k),
        (None, Some(_)) => protocol::CvRun::Merge,
        (None, None) => protocol::CvRun::All { jobs },
    };
    let launch = |k: usize| launch_fold(k, folds);
    match protocol::cross_validate_as(&a.options(), folds, how, Some(&launch), |i, line| touchstone_data::note!("fold {}/{folds}: {line}", i + 1))? {
        protocol::CvOutcome::Aggregate(cv) => {
            say!("{} {}, {:.0} s; {}", a.model, cv.summary_line(), t0.elapsed().as_secs_f64(), report_in(a.out_dir()))
        }
        protocol::CvOutcome::Fold(r) => {
            let k = fold.unwrap_or_default();
            say!(
                "{} fold {k}/{folds}: {}, {:.0} s; {}",
                a.model,
                r.summary_line(),
                t0.elapsed().as_secs_f64(),
                report_in(&a.out_dir().join(format!("fold-{k}")))
            )
        }
    }
    Ok(())
}

/// The CV's folder: `--out DIR`, or `--merge DIR` (the same folder when both are given).
fn cv_folder(a: &TrainArgs, merge: Option<&Path>) -> Result<TrainArgs> {
    let folder = match (merge, &a.out) {
        (Some(m), None) => m.to_path_buf(),
        (Some(m), Some(out)) if out == m => m.to_path_buf(),
        (Some(m), Some(out)) => anyhow::bail!("--merge {} and --out {}: two folders for one cv; give one of them", m.display(), out.display()),
        (None, Some(out)) => out.clone(),
        (None, None) => anyhow::bail!("cv: --out DIR is required (the folds' folder), or --merge DIR to aggregate it"),
    };
    Ok(TrainArgs { out: Some(folder), ..a.clone() })
}

/// `cv --jobs N`'s fold process: this program with the same arguments, less `--jobs`, plus
/// `--fold K`; its stderr forwarded line by line (it is not a terminal, so it prints epoch lines
/// instead of progress bars), its error line kept for the failure.
fn launch_fold(k: usize, folds: usize) -> Result<()> {
    use std::io::BufRead;
    let mut args: Vec<std::ffi::OsString> = Vec::new();
    let mut skip_value = false;
    for arg in std::env::args_os().skip(1) {
        if std::mem::take(&mut skip_value) {
            continue;
        }
        match arg.to_str() {
            Some("--jobs") => skip_value = true,
            Some(s) if s.starts_with("--jobs=") => {}
            _ => args.push(arg),
        }
    }
    let exe = std::env::current_exe().context("cv --jobs: cannot find this program to start a fold")?;
    let mut child = std::process::Command::new(&exe)
        .args(&args)
        .args(["--fold", &k.to_string()])
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .with_context(|| format!("cv --jobs: cannot start {} for fold {k}", exe.display()))?;
    let mut error = None;
    if let Some(stderr) = child.stderr.take() {
        for line in std::io::BufReader::new(stderr).lines().map_while(std::result::Result::ok) {
            if let Some(e) = line.strip_prefix("error: ") {
                error = Some(e.to_string());
            } else {
                touchstone_data::note!("[fold {k}/{folds}] {line}");
            }
        }
    }
    let status = child.wait().with_context(|| format!("cv --jobs: fold {k}"))?;
    match (status.success(), error) {
        (true, _) => Ok(()),
        (false, Some(e)) => anyhow::bail!("{e}"),
        (false, None) => anyhow::bail!("the fold process ended with {status}"),
    }
}

pub fn ablation(a: &TrainArgs, holdout: f64) -> Result<()> {
    let r = touchstone_eval::ablation::ablation(&a.options(), holdout)?;
    say!("ablation: leading modality {}; {}", r["leading_modality"].as_str().unwrap_or_default(), report_in(a.out_dir()));
    Ok(())
}

pub fn sim2real(a: &TrainArgs, real: &str, ns: &str) -> Result<()> {
    let counts: Vec<usize> = ns
        .split(',')
        .map(|n| n.trim().parse::<usize>().with_context(|| format!("--n `{n}`: expected a count of real samples")))
        .collect::<Result<_>>()?;
    touchstone_eval::sim2real::sim2real(&a.options(), real, &counts)?;
    say!("sim2real: {}", report_in(a.out_dir()));
    Ok(())
}

pub fn bench(o: &touchstone_eval::bench::BenchOptions) -> Result<()> {
    for line in touchstone_eval::bench::bench(o)? {
        say!("{line}");
    }
    Ok(())
}
