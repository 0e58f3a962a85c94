//! `touchstone sweep`: the Cartesian grid of cross-validations (`--grid "seed=1,2;window=1.5,1.7"`),
//! each point a `cv` in its own folder, resumable, runnable as one command or as (point, fold)
//! tasks on any scheduler (`--list-tasks`), and merged into one ranked report.
//!
//! A grid key is a `cv` / `train` option (`seed`, `features`, `epochs`, `model`, ...) or an
//! option of the data spec's format (`window`, `stride`, ...; appended to `--data` as
//! `?key=value`). Each (point, fold) is exactly `touchstone cv ... --fold K` with the point's
//! options, so the same tasks give the same folds whether this command, a SLURM array or a Dask
//! cluster runs them; `--merge` is `cv --merge` for every point and the sweep's report.

use crate::experiment::with_overrides;
use crate::plot;
use crate::protocol::{self, CvOptions, CvOutcome, TrainOptions};
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::path::Path;
#[cfg(test)]
use std::path::PathBuf;
use touchstone_data::io;

/// `touchstone sweep`'s options: the training run every point starts from, the grid, and how it
/// runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, clap::Args)]
pub struct SweepOptions {
    /// Every point's training run before the grid's values (`--out` is the sweep's folder; point
    /// P's cross-validation is OUT/P/).
    #[command(flatten)]
    #[serde(flatten)]
    pub train: TrainOptions,
    /// The grid: `KEY=V1,V2,...;KEY=...`, every combination a point (the first key varies
    /// slowest). KEY is a cv/train option (seed, features, model, epochs, lr, ...) or an option
    /// of the data spec's format (window, stride, ...). `none` clears an option; a value with
    /// commas goes in brackets: `features=[spectrogram:window=20,hop=10],none`.
    #[arg(long)]
    pub grid: String,
    /// Folds of every point's cross-validation.
    #[arg(long, default_value_t = SweepOptions::default().folds)]
    pub folds: usize,
    /// Run every (point, fold) as a process of its own (`touchstone cv ... --fold K`, the lines
    /// `--list-tasks` prints), --jobs at a time, then merge; else the folds run in this process,
    /// one after another.
    #[arg(long)]
    pub fold_tasks: bool,
    /// (point, fold) tasks run at once with --fold-tasks, each on --threads threads.
    #[arg(long, default_value_t = SweepOptions::default().jobs)]
    pub jobs: usize,
    /// Train nothing: print one command line per unfinished (point, fold) for any scheduler
    /// (then `sweep ... --merge`). Finished folds are left out.
    #[arg(long, conflicts_with = "merge")]
    pub list_tasks: bool,
    /// Train nothing: merge every point's finished folds (`cv --merge`) and write
    /// OUT/report.json, report.md and ranking.png. A point with a missing fold is named.
    #[arg(long)]
    pub merge: bool,
}

impl Default for SweepOptions {
    fn default() -> Self {
        SweepOptions { train: TrainOptions::default(), grid: String::new(), folds: 5, fold_tasks: false, jobs: 1, list_tasks: false, merge: false }
    }
}

/// Most points a grid may have (a typo like `seed=1,...,10000` is refused before anything runs).
pub const MAX_POINTS: usize = 10_000;

/// One point of the grid as it is reported.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SweepPoint {
    /// The point's folder under the sweep's (its cross-validation's `--out`).
    pub name: String,
    /// The grid's values at this point, by key, as given.
    pub params: serde_json::Map<String, Value>,
    /// Mean test accuracy over the folds (classification; null for other tasks).
    pub mean_accuracy: Option<f64>,
    /// Its standard deviation over the folds.
    pub sd_accuracy: Option<f64>,
    /// Mean over folds of the worst class's accuracy (Acc_min).
    pub mean_acc_min: Option<f64>,
    /// The point's rank by mean accuracy (1 = best).
    pub rank: usize,
    /// The point's cross-validation report (`NAME/report.json`), in full.
    pub cv: Value,
}

/// `OUT/report.json`: every point, ranked.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SweepReport {
    /// The model the grid starts from.
    pub model: String,
    /// The data spec the grid starts from.
    pub data: String,
    /// The grid, key by key, values as given.
    pub grid: Vec<(String, Vec<String>)>,
    /// Folds per point.
    pub folds: usize,
    /// The points in grid order.
    pub points: Vec<SweepPoint>,
    /// The best point's folder (highest mean accuracy).
    pub best: Option<String>,
}

/// What a sweep produced: the report, or (`--list-tasks`) the task command lines.
#[derive(Debug, Serialize)]
#[serde(untagged)]
pub enum SweepOutcome {
    /// Every point merged.
    Report(SweepReport),
    /// One shell command line per unfinished (point, fold).
    Tasks(Vec<String>),
}

/// Starts one task: the arguments after the program's name (`["cv", "--data", ...]`) and a label
/// for its progress lines (`POINT fold K`); the front door knows how (the CLI starts itself).
pub type TaskLauncher<'a> = dyn Fn(&[String], &str) -> Result<()> + Sync + 'a;

/// A grid point: its folder name, its values, and the cross-validation it is.
#[derive(Debug, Clone)]
struct Point {
    name: String,
    params: Vec<(String, String)>,
    cv: CvOptions,
}

/// Runs the sweep as `o` says. `launch` starts (point, fold) tasks for `--fold-tasks`.
pub fn run(o: &SweepOptions, launch: Option<&TaskLauncher<'_>>) -> Result<SweepOutcome> {
    let grid = parse_grid(&o.grid)?;
    let points = points(o, &grid)?;
    if o.list_tasks {
        return Ok(SweepOutcome::Tasks(unfinished(&points)?.into_iter().map(|(i, k)| shell_line(&task_args(&points[i].cv, k))).collect()));
    }
    if o.jobs == 0 || o.jobs > protocol::MAX_JOBS {
        bail!("--jobs {}: expected 1 to {} tasks at once", o.jobs, protocol::MAX_JOBS);
    }
    if o.jobs > 1 && !o.fold_tasks {
        bail!("--jobs {}: runs (point, fold) tasks as processes, which needs --fold-tasks", o.jobs);
    }
    let _lock = protocol::lock_out(&o.train.out)?;
    for p in &points {
        stamp_point(p)?;
    }
    if !o.merge {
        check_points(&points)?;
        let pending = unfinished(&points)?;
        let total = points.len() * o.folds;
        touchstone_data::note!("sweep: {} points × {} folds, {} tasks left", points.len(), o.folds, pending.len());
        if o.fold_tasks {
            let launch = launch.context(
                "--fold-tasks runs each task as a process of its own, which this caller cannot start: run the --list-tasks lines, then --merge",
            )?;
            run_tasks(&points, &pending, o.jobs, launch)?;
        } else {
            for (n, &(i, k)) in pending.iter().enumerate() {
                let p = &points[i];
                touchstone_data::note!(
                    "sweep: task {}/{} ({} of {total} done before): {} fold {k}/{}",
                    n + 1,
                    pending.len(),
                    total - pending.len(),
                    p.name,
                    o.folds
                );
                let fold = CvOptions { fold: Some(k), ..p.cv.clone() };
                protocol::cv(&fold, None, |_, _| {}).with_context(|| format!("point {} fold {k}", p.name))?;
            }
        }
    }
    let mut rows = Vec::with_capacity(points.len());
    for p in &points {
        let cv = match point_report(p)? {
            Some(r) => r,
            None => {
                let merge = CvOptions { merge: true, ..p.cv.clone() };
                match protocol::cv(&merge, None, |_, _| {}).with_context(|| format!("point {}", p.name))? {
                    CvOutcome::Aggregate(a) => serde_json::to_value(a)?,
                    CvOutcome::Fold(_) => unreachable!("a merge aggregates"),
                }
            }
        };
        rows.push((p, cv));
    }
    let report = SweepReport::of(o, &grid, rows);
    io::commit_folder(&o.train.out, |stage| report.write(stage))?;
    Ok(SweepOutcome::Report(report))
}

/// `KEY=V1,V2;KEY=...` as (key, values), in order. Values in `[...]` are taken whole.
pub fn parse_grid(grid: &str) -> Result<Vec<(String, Vec<String>)>> {
    let mut out: Vec<(String, Vec<String>)> = Vec::new();
    for part in split_top(grid, ';')? {
        let part = part.trim();
        if part.is_empty() {
            continue;
        }
        let (key, values) = part.split_once('=').with_context(|| format!("--grid: `{part}` should be KEY=V1,V2,..."))?;
        let key = key.trim().replace('-', "_");
        if key.is_empty() {
            bail!("--grid: `{part}` has no key before `=`");
        }
        if out.iter().any(|(k, _)| *k == key) {
            bail!("--grid: the key `{key}` is given twice");
        }
        let values: Vec<String> = split_top(values, ',')?
            .into_iter()
            .map(|v| {
                let v = v.trim();
                v.strip_prefix('[').and_then(|v| v.strip_suffix(']')).unwrap_or(v).to_string()
            })
            .collect();
        if let Some(empty) = values.iter().position(String::is_empty) {
            bail!("--grid: `{key}` has an empty value (value {})", empty + 1);
        }
        out.push((key, values));
    }
    if out.is_empty() {
        bail!("--grid: expected KEY=V1,V2,...;KEY=... (e.g. \"seed=1,2,3;window=1.5,1.7\")");
    }
    Ok(out)
}

/// `s` split at `sep` outside brackets.
fn split_top(s: &str, sep: char) -> Result<Vec<&str>> {
    let (mut depth, mut start, mut parts) = (0usize, 0usize, Vec::new());
    for (i, c) in s.char_indices() {
        match c {
            '[' => depth += 1,
            ']' => depth = depth.checked_sub(1).with_context(|| format!("--grid: `]` without `[` in `{s}`"))?,
            c if c == sep && depth == 0 => {
                parts.push(&s[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    if depth != 0 {
        bail!("--grid: `[` without `]` in `{s}`");
    }
    parts.push(&s[start..]);
    Ok(parts)
}

/// Options that are not the grid's to vary: where the points go, and how one cv runs.
const NOT_GRID_KEYS: [&str; 5] = ["out", "folds", "jobs", "fold", "merge"];

/// Every point of the grid, its options checked (no data is read yet).
fn points(o: &SweepOptions, grid: &[(String, Vec<String>)]) -> Result<Vec<Point>> {
    if o.folds < 2 {
        bail!("--folds {}: expected at least 2", o.folds);
    }
    let base = CvOptions { train: o.train.clone(), folds: o.folds, jobs: 1, fold: None, merge: false };
    let fields = serde_json::to_value(&base)?;
    let fields = fields.as_object().context("cv options serialise to an object")?;
    let format = touchstone_data::DataSpec::parse(&o.train.data)?.format;
    let data_keys = touchstone_data::formats::load_options(&format);
    for (key, _) in grid {
        if NOT_GRID_KEYS.contains(&key.as_str()) {
            bail!("--grid: `{key}` is the sweep's own (give --{} once, outside the grid)", key.replace('_', "-"));
        }
        let generic = touchstone_data::spec::GENERIC_OPTIONS.contains(&key.as_str());
        if !fields.contains_key(key) && !data_keys.contains(&key.as_str()) && !generic {
            bail!(
                "--grid: unknown key `{key}`: expected a cv option ({}) or an option of {format}: data ({})",
                fields.keys().filter(|k| !NOT_GRID_KEYS.contains(&k.as_str())).map(String::as_str).collect::<Vec<_>>().join(", "),
                if data_keys.is_empty() { "none".to_string() } else { data_keys.join(", ") }
            );
        }
    }
    let n: usize = grid.iter().try_fold(1usize, |n, (_, v)| n.checked_mul(v.len())).filter(|&n| n <= MAX_POINTS).with_context(|| {
        format!("--grid: more than {MAX_POINTS} points ({})", grid.iter().map(|(k, v)| format!("{k}: {}", v.len())).collect::<Vec<_>>().join(" × "))
    })?;
    let width = n.to_string().len();
    let mut out = Vec::with_capacity(n);
    for index in 0..n {
        // Mixed radix, the last key fastest.
        let (mut rest, mut params) = (index, vec![(String::new(), String::new()); grid.len()]);
        for (j, (key, values)) in grid.iter().enumerate().rev() {
            params[j] = (key.clone(), values[rest % values.len()].clone());
            rest /= values.len();
        }
        let (mut over, mut data) = (serde_json::Map::new(), o.train.data.clone());
        for (key, value) in &params {
            if fields.contains_key(key) {
                over.insert(key.clone(), option_value(value));
            } else {
                data = with_spec_option(&data, key, value)?;
            }
        }
        let label: Vec<String> = params.iter().map(|(k, v)| format!("{k}={v}")).collect();
        let name = folder_name(index + 1, width, &label.join("_"));
        let mut cv: CvOptions = with_overrides(&base, &Value::Object(over)).with_context(|| format!("--grid point {}", label.join(", ")))?;
        cv.train.data = data;
        cv.train.out = o.train.out.join(&name);
        out.push(Point { name, params, cv });
    }
    Ok(out)
}

/// A grid value as the option wants it: JSON where it reads as JSON (numbers, booleans), `none`
/// as no value, else the text.
fn option_value(value: &str) -> Value {
    match value {
        "none" | "null" => Value::Null,
        v => serde_json::from_str::<Value>(v).ok().filter(|j| !j.is_object() && !j.is_array()).unwrap_or_else(|| Value::String(v.to_string())),
    }
}

/// A grid value as it was given (`none` for a cleared option).
fn grid_text(v: &Value) -> String {
    match v {
        Value::Null => "none".to_string(),
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// The data spec with `key=value` set (replaced where the spec has it).
fn with_spec_option(spec: &str, key: &str, value: &str) -> Result<String> {
    let (head, query) = spec.split_once('?').unwrap_or((spec, ""));
    let mut pairs: Vec<String> = query.split('&').filter(|kv| !kv.is_empty() && kv.split('=').next() != Some(key)).map(str::to_string).collect();
    if value != "none" {
        pairs.push(format!("{key}={value}"));
    }
    let out = if pairs.is_empty() { head.to_string() } else { format!("{head}?{}", pairs.join("&")) };
    touchstone_data::DataSpec::parse(&out)?;
    Ok(out)
}

/// `NN-key=value_key=value`, with characters a file name should not hold replaced.
fn folder_name(index: usize, width: usize, label: &str) -> String {
    let clean: String = label.chars().map(|c| if c.is_ascii_alphanumeric() || "._=+-".contains(c) { c } else { '_' }).take(120).collect();
    format!("{index:0width$}-{clean}")
}

/// The stamp every point folder carries: the grid's values and the cv options they made.
const POINT_STAMP: &str = "point.json";

fn point_stamp(p: &Point) -> Result<Value> {
    // Not `out`: the folder is where the stamp is, whichever path (relative, absolute) led here.
    let mut cv = serde_json::to_value(&p.cv)?;
    if let Some(o) = cv.as_object_mut() {
        o.remove("out");
    }
    Ok(serde_json::json!({ "params": p.params, "cv": cv }))
}

/// Writes a point's stamp, or checks the one it has: a folder made by other options is refused
/// (a resumed sweep must not mix two sweeps' folds).
fn stamp_point(p: &Point) -> Result<()> {
    let path = p.cv.train.out.join(POINT_STAMP);
    let want = point_stamp(p)?;
    if path.exists() {
        let text = std::fs::read_to_string(&path).with_context(|| format!("{}: cannot read it", path.display()))?;
        let mut have: Value = serde_json::from_str(&text).with_context(|| format!("{}: not valid JSON", path.display()))?;
        if let Some(cv) = have.get_mut("cv").and_then(Value::as_object_mut) {
            cv.remove("out");
        }
        if have.get("cv") != want.get("cv") {
            bail!("{}: this point was run with other options; give the sweep its first flags again, or another --out", path.display());
        }
        return Ok(());
    }
    std::fs::create_dir_all(&p.cv.train.out).with_context(|| format!("{}: cannot create it", p.cv.train.out.display()))?;
    Ok(io::write_json_atomic(&path, &want)?)
}

/// Every point's data spec loads and its options make a training recipe and a fold plan (model
/// name, features, folds against classes, ...): what a fold would find wrong, found before any
/// point trains. Each data spec is read once.
fn check_points(points: &[Point]) -> Result<()> {
    let mut specs: Vec<&str> = points.iter().map(|p| p.cv.train.data.as_str()).collect();
    specs.sort_unstable();
    specs.dedup();
    for spec in specs {
        let ds = protocol::load_supervised(spec)?;
        for p in points.iter().filter(|p| p.cv.train.data == spec) {
            protocol::check_cv(&p.cv.train, &ds, p.cv.folds).with_context(|| format!("point {}", p.name))?;
        }
    }
    Ok(())
}

/// The (point, fold) pairs still to train: not in a finished point, not committed.
fn unfinished(points: &[Point]) -> Result<Vec<(usize, usize)>> {
    let mut pending = Vec::new();
    for (i, p) in points.iter().enumerate() {
        if point_report(p)?.is_some() {
            continue;
        }
        for k in 1..=p.cv.folds {
            if !fold_finished(&p.cv.train.out, k)? {
                pending.push((i, k));
            }
        }
    }
    Ok(pending)
}

/// Whether fold K of a cv folder is committed (its report and stamp are there).
fn fold_finished(out: &Path, k: usize) -> Result<bool> {
    let dir = out.join(format!("fold-{k}"));
    if !dir.is_dir() {
        return Ok(false);
    }
    let committed = io::finish_pending_commit(&dir)?;
    Ok(committed.path("report.json").exists() && committed.path(protocol::FOLD_STAMP).exists())
}

/// The point's aggregate report, when a merge of it is committed after its folds.
fn point_report(p: &Point) -> Result<Option<Value>> {
    let committed = io::finish_pending_commit(&p.cv.train.out)?;
    let Ok(bytes) = committed.read("report.json", io::MAX_TEXT_BYTES) else { return Ok(None) };
    let path = p.cv.train.out.join("report.json");
    let report: Value = serde_json::from_slice(&bytes).with_context(|| format!("{}: not valid JSON", path.display()))?;
    // A fold written after the merge (a rerun task) makes the aggregate stale: merge again.
    let merged = std::fs::metadata(&path).and_then(|m| m.modified()).ok();
    for k in 1..=p.cv.folds {
        let fold = p.cv.train.out.join(format!("fold-{k}/report.json"));
        match (merged, std::fs::metadata(&fold).and_then(|m| m.modified()).ok()) {
            (Some(m), Some(f)) if f <= m => {}
            _ => return Ok(None),
        }
    }
    Ok(Some(report))
}

/// The (point, fold) tasks as processes, `jobs` at a time; the first failure stops new ones.
fn run_tasks(points: &[Point], pending: &[(usize, usize)], jobs: usize, launch: &TaskLauncher<'_>) -> Result<()> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let failure: std::sync::Mutex<Option<(usize, anyhow::Error)>> = std::sync::Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..jobs.min(pending.len()) {
            scope.spawn(|| loop {
                let n = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                let failed = failure.lock().unwrap_or_else(|p| p.into_inner()).is_some();
                if n >= pending.len() || failed {
                    return;
                }
                let (i, k) = pending[n];
                touchstone_data::note!("sweep: task {}/{}: {} fold {k}", n + 1, pending.len(), points[i].name);
                if let Err(e) = launch(&task_args(&points[i].cv, k), &format!("{} fold {k}", points[i].name)) {
                    let mut f = failure.lock().unwrap_or_else(|p| p.into_inner());
                    if f.as_ref().is_none_or(|(first, _)| n < *first) {
                        *f = Some((n, e.context(format!("point {} fold {k}", points[i].name))));
                    }
                }
            });
        }
    });
    match failure.into_inner().unwrap_or_else(|p| p.into_inner()) {
        Some((_, e)) => Err(e),
        None => Ok(()),
    }
}

/// `cv` and the flags that make `cv`'s options `o`, then `--fold K`: the fields that differ from
/// the defaults, each as its clap flag (`--field-name value`, a `true` switch as `--field-name`).
pub fn task_args(o: &CvOptions, fold: usize) -> Vec<String> {
    let value = serde_json::to_value(o).unwrap_or_default();
    let default = serde_json::to_value(CvOptions::default()).unwrap_or_default();
    let mut args = vec!["cv".to_string()];
    if let (Some(v), Some(d)) = (value.as_object(), default.as_object()) {
        for (key, x) in v {
            let always = ["data", "model", "out"].contains(&key.as_str());
            if ["jobs", "fold", "merge"].contains(&key.as_str()) || (!always && d.get(key) == Some(x)) {
                continue;
            }
            let flag = format!("--{}", key.replace('_', "-"));
            match x {
                Value::Bool(true) => args.push(flag),
                Value::Bool(false) | Value::Null => {}
                Value::String(s) => args.extend([flag, s.clone()]),
                other => args.extend([flag, other.to_string()]),
            }
        }
    }
    args.extend(["--fold".to_string(), fold.to_string()]);
    args
}

/// `touchstone ARGS` as one shell command line (each argument quoted where the shell would
/// split or expand it).
pub fn shell_line(args: &[String]) -> String {
    std::iter::once("touchstone".to_string())
        .chain(args.iter().map(|a| {
            if !a.is_empty() && a.chars().all(|c| c.is_ascii_alphanumeric() || "-_./:=,+@%".contains(c)) {
                a.clone()
            } else {
                format!("'{}'", a.replace('\'', r"'\''"))
            }
        }))
        .collect::<Vec<_>>()
        .join(" ")
}

impl SweepReport {
    fn of(o: &SweepOptions, grid: &[(String, Vec<String>)], rows: Vec<(&Point, Value)>) -> SweepReport {
        let num = |v: &Value, k: &str| v.get(k).and_then(Value::as_f64);
        let mut points: Vec<SweepPoint> = rows
            .into_iter()
            .map(|(p, cv)| SweepPoint {
                name: p.name.clone(),
                params: p.params.iter().map(|(k, v)| (k.clone(), option_value(v))).collect(),
                mean_accuracy: num(&cv, "mean_accuracy"),
                sd_accuracy: num(&cv, "sd_accuracy"),
                mean_acc_min: num(&cv, "mean_acc_min"),
                rank: 0,
                cv,
            })
            .collect();
        let mut order: Vec<usize> = (0..points.len()).collect();
        // Highest mean accuracy first; ties (and points without one) keep grid order.
        order.sort_by(|&a, &b| points[b].mean_accuracy.unwrap_or(f64::NEG_INFINITY).total_cmp(&points[a].mean_accuracy.unwrap_or(f64::NEG_INFINITY)));
        for (rank, &i) in order.iter().enumerate() {
            points[i].rank = rank + 1;
        }
        let best = order.first().filter(|&&i| points[i].mean_accuracy.is_some()).map(|&i| points[i].name.clone());
        SweepReport { model: o.train.model.clone(), data: o.train.data.clone(), grid: grid.to_vec(), folds: o.folds, points, best }
    }

    fn ranked(&self) -> Vec<&SweepPoint> {
        let mut r: Vec<&SweepPoint> = self.points.iter().collect();
        r.sort_by_key(|p| p.rank);
        r
    }

    /// `report.md`: the points ranked, one row each.
    pub fn markdown(&self) -> String {
        let f = |x: Option<f64>| x.map_or("—".to_string(), |v| format!("{v:.4}"));
        let mut md = format!(
            "# Sweep: {} on {}\n\n{} points × {} folds; grid {}.\n\n| rank | point | {} | mean accuracy | SD | mean Acc_min |\n|---|---|{}---|---|---|\n",
            self.model,
            self.data,
            self.points.len(),
            self.folds,
            self.grid.iter().map(|(k, v)| format!("`{k}` ∈ {{{}}}", v.join(", "))).collect::<Vec<_>>().join(", "),
            self.grid.iter().map(|(k, _)| k.as_str()).collect::<Vec<_>>().join(" | "),
            "---|".repeat(self.grid.len())
        );
        for p in self.ranked() {
            let values: Vec<String> = self.grid.iter().map(|(k, _)| p.params.get(k).map(grid_text).unwrap_or_default()).collect();
            md += &format!(
                "| {} | `{}` | {} | {} | {} | {} |\n",
                p.rank,
                p.name,
                values.join(" | "),
                f(p.mean_accuracy),
                f(p.sd_accuracy),
                f(p.mean_acc_min)
            );
        }
        md
    }

    /// Writes `report.json`, `report.md` and `ranking.png` (classification) into `dir`.
    pub fn write(&self, dir: &Path) -> Result<()> {
        io::write_json_atomic(&dir.join("report.json"), self)?;
        io::write_atomic(&dir.join("report.md"), self.markdown().as_bytes())?;
        let bars: Vec<(String, f64, f64)> =
            self.ranked().iter().filter_map(|p| Some((p.name.clone(), p.mean_accuracy?, p.sd_accuracy.unwrap_or(0.0)))).collect();
        if !bars.is_empty() {
            plot::ranked_bars_png(
                &dir.join("ranking.png"),
                &format!("{} sweep: mean accuracy over {} folds (± SD)", self.model, self.folds),
                "mean accuracy",
                &bars,
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grids_parse_in_order_with_bracketed_values_and_refuse_mistakes() {
        let g = parse_grid("seed=1,2,3; window=1.5,1.7 ;features=[spectrogram:window=20,hop=10],none").unwrap();
        assert_eq!(g[0], ("seed".to_string(), vec!["1".into(), "2".into(), "3".into()]));
        assert_eq!(g[1].1, vec!["1.5".to_string(), "1.7".into()]);
        assert_eq!(g[2].1, vec!["spectrogram:window=20,hop=10".to_string(), "none".into()]);
        for (bad, says) in
            [("", "expected KEY="), ("seed", "should be KEY="), ("seed=1;seed=2", "twice"), ("seed=1,,2", "empty value"), ("f=[a,b", "without `]`")]
        {
            let e = parse_grid(bad).unwrap_err().to_string();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }

    fn sweep(grid: &str) -> SweepOptions {
        SweepOptions {
            train: TrainOptions { data: "vulpi:/d".into(), model: "tcn-light".into(), out: "/s".into(), ..TrainOptions::default() },
            grid: grid.into(),
            folds: 3,
            ..SweepOptions::default()
        }
    }

    #[test]
    fn points_are_the_cartesian_product_with_options_and_data_keys_in_their_place() {
        let o = sweep("seed=1,2;window=1.5,1.7;features=none,spectrogram");
        let p = points(&o, &parse_grid(&o.grid).unwrap()).unwrap();
        assert_eq!(p.len(), 8);
        assert_eq!(p[0].name, "1-seed=1_window=1.5_features=none");
        assert_eq!(p[7].name, "8-seed=2_window=1.7_features=spectrogram");
        assert_eq!(
            (p[5].cv.train.seed, p[5].cv.train.data.as_str(), p[5].cv.train.features.as_deref()),
            (2, "vulpi:/d?window=1.5", Some("spectrogram"))
        );
        assert_eq!(p[5].cv.train.out, PathBuf::from("/s").join(&p[5].name));
        assert_eq!(p[0].cv.folds, 3);
        // A data key replaces the spec's own value.
        assert_eq!(with_spec_option("vulpi:/d?window=1&stride=0.2", "window", "2").unwrap(), "vulpi:/d?stride=0.2&window=2");
        for (grid, says) in [("sead=1", "unknown key `sead`"), ("out=a", "the sweep's own"), ("seed=x", "seed"), ("epochs=-1", "epochs")] {
            let o = sweep(grid);
            let e = format!("{:#}", points(&o, &parse_grid(&o.grid).unwrap()).unwrap_err());
            assert!(e.contains(says), "{grid}: {e}");
        }
    }

    /// A task's command line parses back (through clap, as the CLI does) to the point's options.
    #[test]
    fn task_lines_are_the_points_cv_options() {
        use clap::Parser;
        #[derive(Parser)]
        struct Cv {
            #[command(flatten)]
            cv: CvOptions,
        }
        let o = sweep("lr=0.002;features=[spectrogram:window=20,hop=10];no_class_weights=true;epochs=7");
        let p = &points(&o, &parse_grid(&o.grid).unwrap()).unwrap()[0];
        let args = task_args(&p.cv, 2);
        let parsed = Cv::try_parse_from(std::iter::once("cv".to_string()).chain(args[1..].iter().cloned())).unwrap().cv;
        let want = CvOptions { fold: Some(2), ..p.cv.clone() };
        assert_eq!(CvOptions { train: TrainOptions { show_progress: want.train.show_progress, ..parsed.train }, ..parsed }, want);
        let line = shell_line(&args);
        assert!(line.starts_with("touchstone cv --data vulpi:/d") && line.ends_with("--fold 2"), "{line}");
        // Colons, commas and equals signs need no quotes; a space or a quote does.
        assert!(line.contains(" --features spectrogram:window=20,hop=10 "), "{line}");
        assert_eq!(shell_line(&["a b".into(), "it's".into()]), r"touchstone 'a b' 'it'\''s'");
    }
}
