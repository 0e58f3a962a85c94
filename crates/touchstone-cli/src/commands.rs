//! One function per subcommand: clap's arguments → the experiment's options → one library call
//! → print. The work lives in `touchstone-eval` and the crates below it.

use anyhow::{Context, Result};
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::time::Instant;
use touchstone_eval::protocol::{self, CvOptions, EvalOptions, TrainRunOptions};

fn report_in(dir: &Path) -> String {
    format!("report in {}", dir.join("report.json").display())
}

pub fn inspect(spec: &str) -> Result<()> {
    for line in touchstone_eval::inspect::inspect(spec)? {
        say!("{line}");
    }
    Ok(())
}

pub fn train(o: &TrainRunOptions) -> Result<()> {
    let r = protocol::train(&o.train, o.holdout)?;
    say!("{}: {}; {}", o.train.model, r.summary_line(), report_in(&o.train.out));
    Ok(())
}

pub fn eval(o: &EvalOptions) -> Result<()> {
    let r = protocol::eval(o)?;
    say!("{} on {} ({}): {}; {}", o.model.display(), o.data, o.split, r.summary_line(), report_in(&o.out_dir()));
    Ok(())
}

/// How this command line was started: what `cv --jobs` needs to start its fold processes.
pub struct Invocation {
    /// The arguments after the program's name.
    pub args: Vec<OsString>,
    /// The command that starts this command line again (the binary, or `python -m touchstone`).
    pub relaunch: Vec<OsString>,
    /// `--threads`, which a sweep's task processes are given too.
    pub threads: usize,
}

/// Runs `touchstone ARGS` (this command line started again) to completion; its stderr forwarded
/// line by line with `prefix`, its `error:` line kept for the failure.
fn run_child(invocation: &Invocation, args: &[OsString], prefix: &str) -> Result<()> {
    use std::io::BufRead;
    let (exe, first) = invocation.relaunch.split_first().context("cannot find this program to start a process of its own")?;
    let mut child = std::process::Command::new(exe)
        .args(first)
        .args(args)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .with_context(|| format!("cannot start {} for {prefix}", Path::new(exe).display()))?;
    let mut error = None;
    if let Some(stderr) = child.stderr.take() {
        for line in std::io::BufReader::new(stderr).lines().map_while(std::result::Result::ok) {
            if let Some(e) = line.strip_prefix("error: ") {
                error = Some(e.to_string());
            } else {
                touchstone_data::note!("[{prefix}] {line}");
            }
        }
    }
    let status = child.wait().with_context(|| prefix.to_string())?;
    match (status.success(), error) {
        (true, _) => Ok(()),
        (false, Some(e)) => anyhow::bail!("{e}"),
        (false, None) => anyhow::bail!("the process ended with {status}"),
    }
}

/// `sweep`: the report's ranking, or (`--list-tasks`) one command line per task on stdout.
pub fn sweep(o: &touchstone_eval::sweep::SweepOptions, invocation: &Invocation) -> Result<()> {
    let launch = |args: &[String], label: &str| {
        // A task runs on this sweep's --threads (its own command line has none).
        let args: Vec<OsString> = ["--threads".to_string(), invocation.threads.to_string()].iter().chain(args).map(OsString::from).collect();
        run_child(invocation, &args, label)
    };
    match touchstone_eval::sweep::run(o, Some(&launch))? {
        touchstone_eval::sweep::SweepOutcome::Tasks(lines) => {
            for line in lines {
                say!("{line}");
            }
        }
        touchstone_eval::sweep::SweepOutcome::Report(r) => {
            say!("{}", r.markdown().trim_end());
            say!("{}", report_in(&o.train.out));
        }
    }
    Ok(())
}

pub fn cv(mut o: CvOptions, merge: Option<Option<PathBuf>>, invocation: &Invocation) -> Result<()> {
    let t0 = Instant::now();
    o.train.out = cv_folder(&o.train.out, merge.as_ref().map(|m| m.as_deref()))?;
    o.merge = merge.is_some();
    let folds = o.folds;
    let launch = |k: usize| launch_fold(k, folds, invocation);
    let (model, out) = (&o.train.model, &o.train.out);
    match protocol::cv(&o, Some(&launch), |i, line| touchstone_data::note!("fold {}/{folds}: {line}", i + 1))? {
        protocol::CvOutcome::Aggregate(cv) => {
            say!("{model} {}, {:.0} s; {}", cv.summary_line(), t0.elapsed().as_secs_f64(), report_in(out))
        }
        protocol::CvOutcome::Fold(r) => {
            let k = o.fold.unwrap_or_default();
            say!("{model} fold {k}/{folds}: {}, {:.0} s; {}", r.summary_line(), t0.elapsed().as_secs_f64(), report_in(&out.join(format!("fold-{k}"))))
        }
    }
    Ok(())
}

/// The CV's folder: `--out DIR` (empty when not given), or `--merge DIR` (the same folder when
/// both are given).
fn cv_folder(out: &Path, merge: Option<Option<&Path>>) -> Result<PathBuf> {
    let out = Some(out).filter(|o| !o.as_os_str().is_empty());
    Ok(match (merge.flatten(), out) {
        (Some(m), None) => m.to_path_buf(),
        (Some(m), Some(out)) if out == m => m.to_path_buf(),
        (Some(m), Some(out)) => anyhow::bail!("--merge {} and --out {}: two folders for one cv; give one of them", m.display(), out.display()),
        (None, Some(out)) => out.to_path_buf(),
        (None, None) => anyhow::bail!("cv: --out DIR is required (the folds' folder), or --merge DIR to aggregate it"),
    })
}

/// `cv --jobs N`'s fold process: this command line started again with the same arguments, less
/// `--jobs`, plus `--fold K` (it is not a terminal, so it prints epoch lines instead of
/// progress bars).
fn launch_fold(k: usize, folds: usize, invocation: &Invocation) -> Result<()> {
    let mut args: Vec<OsString> = Vec::new();
    let mut skip_value = false;
    for arg in invocation.args.iter().cloned() {
        if std::mem::take(&mut skip_value) {
            continue;
        }
        match arg.to_str() {
            Some("--jobs") => skip_value = true,
            Some(s) if s.starts_with("--jobs=") => {}
            _ => args.push(arg),
        }
    }
    args.extend(["--fold".into(), k.to_string().into()]);
    run_child(invocation, &args, &format!("fold {k}/{folds}"))
}

pub fn ablation(o: &touchstone_eval::ablation::AblationOptions) -> Result<()> {
    let r = touchstone_eval::ablation::run(o)?;
    say!("ablation: leading modality {}; {}", r.leading_modality, report_in(&o.train.out));
    Ok(())
}

pub fn sim2real(o: &touchstone_eval::sim2real::Sim2RealOptions) -> Result<()> {
    touchstone_eval::sim2real::run(o)?;
    say!("sim2real: {}", report_in(&o.train.out));
    Ok(())
}

pub fn compare(o: &touchstone_eval::compare::CompareOptions) -> Result<()> {
    touchstone_eval::compare::run(o)?;
    say!("{}", std::fs::read_to_string(o.out.join("report.md")).unwrap_or_default());
    say!("{}", report_in(&o.out));
    Ok(())
}

pub fn adapt(o: &touchstone_eval::adapt::AdaptRunOptions) -> Result<()> {
    let r = touchstone_eval::adapt::run(o)?;
    say!("{}; {}", r.summary(), report_in(&o.out));
    Ok(())
}

pub fn robustness(o: &touchstone_eval::robustness::RobustnessOptions) -> Result<()> {
    let r = touchstone_eval::robustness::run(o)?;
    say!(
        "{}: clean accuracy {:.4}; {} scenario results, {} sweep curves{}; {}",
        r.model,
        r.clean_accuracy,
        r.scenarios.len(),
        r.sweeps.len(),
        if r.payload.is_some() { ", payload curve" } else { "" },
        report_in(&o.out)
    );
    Ok(())
}

/// `simulate gripper|terrain`: the lines that describe the run.
pub fn simulated(r: Result<touchstone_eval::simulate::SimulationReport>) -> Result<()> {
    for line in r?.lines() {
        say!("{line}");
    }
    Ok(())
}

pub fn bench(o: &touchstone_eval::bench::BenchOptions) -> Result<()> {
    for line in touchstone_eval::bench::bench(o)? {
        say!("{line}");
    }
    Ok(())
}

/// A command's summary as one JSON line on stdout.
pub fn json_line(summary: &impl serde::Serialize) -> Result<()> {
    say!("{}", serde_json::to_string(summary)?);
    Ok(())
}

/// `export`: the flags are checked before the folder is read; the summary is one JSON line.
/// `touchstone inspect-model PATH`: one JSON line.
pub fn inspect_model(path: &Path) -> Result<()> {
    json_line(&touchstone_export::inspect(path).map_err(anyhow::Error::msg)?)
}

pub fn export(model: &Path, format: &str, out: &Path, batch: &str) -> Result<()> {
    let format = touchstone_export::Format::parse(format).map_err(anyhow::Error::msg)?;
    let batch = touchstone_export::Batch::parse(batch).map_err(anyhow::Error::msg)?;
    let summary = touchstone_export::export(model, format, batch, out).map_err(anyhow::Error::msg)?;
    json_line(&summary)
}
