//! `touchstone simulate`: MuJoCo datasets written as `npz:DIR` directories.

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::path::Path;
use touchstone_sim::gripper::{self, GripperConfig, Shape};
use touchstone_sim::terrain::{self, TerrainConfig};
use touchstone_sim::{write_dataset, GeneratedDataset, RunStats};

pub fn default_jobs() -> usize {
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
}

/// A bar on a terminal; otherwise a line every 10 %.
pub fn episode_progress(total: usize, what: &str) -> (ProgressBar, impl Fn(usize) + Sync) {
    let tty = std::io::stderr().is_terminal();
    let bar = if tty { ProgressBar::new(total as u64) } else { ProgressBar::hidden() };
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} episodes [{elapsed_precise} ETA {eta_precise}] {per_sec}").expect("valid template"),
    );
    let b = bar.clone();
    let what = what.to_string();
    let start = std::time::Instant::now();
    let step = (total / 10).max(1);
    let tick = move |done: usize| {
        b.set_position(done as u64);
        if !tty && (done.is_multiple_of(step) || done == total) {
            let el = start.elapsed().as_secs_f64();
            let eta = el / done as f64 * (total - done) as f64;
            touchstone_data::note!("{what}: {done}/{total} episodes, {:.0} s elapsed, ETA {:.0} s", el, eta);
        }
    };
    (bar, tick)
}

/// Writes the dataset; returns its run statistics and the line that describes the run.
fn finish(ds: &GeneratedDataset, out: &Path, what: &str) -> Result<(RunStats, String)> {
    write_dataset(out, ds).with_context(|| format!("writing {}", out.display()))?;
    let s = &ds.stats;
    let line = format!(
        "{what}: {} episodes in {:.1} s on {} threads ({:.1} episodes/s), {} diverged draws re-drawn; dataset npz:{}",
        s.episodes,
        s.seconds,
        s.threads,
        s.episodes_per_s,
        s.redrawn,
        out.display()
    );
    Ok((s.clone(), line))
}

/// `simulate gripper`: soft-gripper squeezes → `npz:out`; returns the lines to print (the
/// hold-phase k-bin table, then the run).
pub fn gripper(shapes: &str, episodes: usize, seed: u64, jobs: usize, domain: &str, out: &Path) -> Result<Vec<String>> {
    let mut lines = Vec::new();
    let shapes = shapes.split(',').map(|s| Shape::parse(s.trim())).collect::<Result<Vec<_>, _>>()?;
    let cfg = GripperConfig { shapes, episodes, seed, threads: jobs, ..Default::default() };
    let cfg = match domain {
        "default" => cfg,
        "shifted" => cfg.shifted_domain(),
        other => anyhow::bail!("--domain `{other}`: expected default or shifted"),
    };
    let (bar, tick) = episode_progress(episodes, "simulate gripper");
    let ds = gripper::generate(&cfg, &tick)?;
    bar.finish_and_clear();
    if let touchstone_sim::dataset::Labels::Reals(k) = &ds.y {
        let hold = gripper::hold_phase(&cfg.ranges);
        lines.push(format!("hold phase (samples {}..{}): mean |a| and |w| per k-bin", hold.start, hold.end));
        lines.push("| k (N/m) | episodes | mean abs acc (m/s^2) | mean abs gyro (rad/s) |\n|---|---|---|---|".to_string());
        for b in gripper::k_bin_profile(&ds.x, k, &cfg.ranges, 10) {
            lines.push(format!("| {:.0}-{:.0} | {} | {:.4} | {:.5} |", b.k_low, b.k_high, b.episodes, b.mean_abs_acc, b.mean_abs_gyro));
        }
    }
    lines.push(finish(&ds, out, "simulate gripper")?.1);
    Ok(lines)
}

pub fn terrain_config(episodes: usize, seed: u64, jobs: usize, spread: Option<f64>) -> TerrainConfig {
    let mut cfg = TerrainConfig { episodes, seed, threads: jobs, ..Default::default() };
    if let Some(s) = spread {
        cfg.ranges.spread = s;
    }
    cfg
}

/// `simulate terrain`: foot steps on 8 terrains → `npz:out`; the run's statistics and its line.
pub fn terrain(cfg: &TerrainConfig, out: &Path) -> Result<(RunStats, String)> {
    let (bar, tick) = episode_progress(cfg.episodes, "simulate terrain");
    let ds = terrain::generate(cfg, &tick)?;
    bar.finish_and_clear();
    finish(&ds, out, "simulate terrain")
}
