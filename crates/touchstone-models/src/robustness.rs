//! How a trained model's accuracy degrades when a sensor gets noisy or dies (thesis ch. 7):
//! the same test set, degraded on one modality at a time (or all), at a list of levels.

use crate::{Result, TrainedModel};
use serde::{Deserialize, Serialize};
use touchstone_data::degrade::Degradation;
use touchstone_data::plot::{line_chart_png, Series};
use touchstone_data::Dataset;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SweepPoint {
    /// The degraded modality (`all` for every channel).
    pub modality: String,
    pub level: f64,
    pub accuracy: f64,
}

/// Accuracy on `ds` with Gaussian noise N(0, σ) (standardised units) added to each modality
/// alone and to all channels, for every σ in `levels`. Deterministic for a given `seed`.
pub fn gaussian_noise_sweep(model: &TrainedModel, ds: &Dataset, levels: &[f64], seed: u64) -> Result<Vec<SweepPoint>> {
    let m = &model.manifest;
    let mut targets: Vec<(String, Vec<usize>)> = m.modalities.iter().map(|md| (md.name.clone(), md.channels.clone())).collect();
    if targets.len() > 1 {
        targets.push(("all".into(), (0..m.channel_names.len()).collect()));
    }
    let mut out = Vec::new();
    for (ti, (name, channels)) in targets.iter().enumerate() {
        for (li, &level) in levels.iter().enumerate() {
            let accuracy = if level == 0.0 {
                model.evaluate(ds)?.accuracy
            } else {
                let noisy = Degradation::Gaussian(level).apply_dataset(ds, channels, &m.standardizer, seed ^ ((ti as u64) << 32 | li as u64))?;
                model.evaluate(&noisy)?.accuracy
            };
            out.push(SweepPoint { modality: name.clone(), level, accuracy });
        }
    }
    Ok(out)
}

/// Accuracy-vs-noise plot, one line per degraded modality.
pub fn sweep_png(path: &std::path::Path, points: &[SweepPoint], title: &str) -> Result<()> {
    let mut names: Vec<&str> = Vec::new();
    for p in points {
        if !names.contains(&p.modality.as_str()) {
            names.push(&p.modality);
        }
    }
    let series: Vec<Series> = names
        .iter()
        .map(|n| Series {
            name: format!("noise on {n}"),
            points: points.iter().filter(|p| p.modality == *n).map(|p| (p.level, p.accuracy)).collect(),
        })
        .collect();
    line_chart_png(path, title, "Gaussian noise SD (standardised units)", "test accuracy", &series, Some((0.0, 1.0)))?;
    Ok(())
}

/// A Markdown table: one row per level, one column per modality.
pub fn sweep_markdown(points: &[SweepPoint]) -> String {
    let mut names: Vec<&str> = Vec::new();
    let mut levels: Vec<f64> = Vec::new();
    for p in points {
        if !names.contains(&p.modality.as_str()) {
            names.push(&p.modality);
        }
        if !levels.contains(&p.level) {
            levels.push(p.level);
        }
    }
    let mut s = format!("| noise SD | {} |\n|---|{}\n", names.iter().map(|n| format!("noise on {n}")).collect::<Vec<_>>().join(" | "), "---|".repeat(names.len()));
    for l in levels {
        let cells: Vec<String> = names
            .iter()
            .map(|n| points.iter().find(|p| p.modality == *n && p.level == l).map(|p| format!("{:.4}", p.accuracy)).unwrap_or_default())
            .collect();
        s += &format!("| {l} | {} |\n", cells.join(" | "));
    }
    s
}
