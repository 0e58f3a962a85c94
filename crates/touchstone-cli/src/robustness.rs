//! `touchstone robustness`: degrade the held-out data of a trained model and report.

use crate::commands::{held_out, load_classification};
use anyhow::{bail, Result};
use std::path::Path;
use touchstone_data::degrade::Payload;
use touchstone_models::robustness::{self, parse_range, RobustnessPlan, Scenario, SweepSpec};
use touchstone_models::TrainedModel;

pub struct Args<'a> {
    pub model: &'a Path,
    pub data: &'a str,
    pub split: &'a str,
    pub scenarios: &'a str,
    pub sweeps: &'a [String],
    pub payload: Option<&'a str>,
    pub force_channels: Option<&'a str>,
    pub swing: &'a str,
    pub seed: u64,
    pub out: &'a Path,
}

/// The three force channels: named (or numbered) by `--force-channels`, else the model's
/// `force` modality.
fn force_channels(model: &TrainedModel, flag: Option<&str>) -> Result<[usize; 3]> {
    let names = &model.manifest.channel_names;
    let picked: Vec<usize> = match flag {
        Some(list) => list
            .split(',')
            .map(str::trim)
            .map(|c| match names.iter().position(|n| n == c) {
                Some(i) => Ok(i),
                None => c.parse::<usize>().ok().filter(|&i| i < names.len()).ok_or_else(|| {
                    anyhow::anyhow!("--force-channels: `{c}` is neither a channel of the model ({}) nor an index below {}", names.join(","), names.len())
                }),
            })
            .collect::<Result<_>>()?,
        None => match model.manifest.modalities.iter().find(|m| m.name == "force") {
            Some(m) => m.channels.clone(),
            None => bail!("--payload needs the force channels: the model declares no `force` modality; pass --force-channels X,Y,Z"),
        },
    };
    match picked.as_slice() {
        &[x, y, z] => Ok([x, y, z]),
        other => bail!("--payload: expected 3 force channels (x, y, z), got {}", other.len()),
    }
}

fn parse_swing(s: &str) -> Result<(f64, f64)> {
    let bad = || anyhow::anyhow!("--swing `{s}`: expected FROM:TO in degrees, e.g. 60:15");
    let (a, b) = s.split_once(':').ok_or_else(bad)?;
    let (a, b): (f64, f64) = (a.trim().parse().map_err(|_| bad())?, b.trim().parse().map_err(|_| bad())?);
    if !(a.is_finite() && b.is_finite()) {
        return Err(bad());
    }
    Ok((a, b))
}

pub fn run(a: &Args) -> Result<()> {
    let model = TrainedModel::load(a.model)?;
    let ds = load_classification(a.data)?;
    model.check_compatible(&ds)?;
    let part = held_out(&model, &ds, a.data, a.split)?;
    if part.is_empty() {
        bail!("{} ({}) holds no samples", a.data, a.split);
    }
    let payload = match a.payload {
        None => None,
        Some(spec) => {
            let levels = parse_range("--payload", spec)?;
            let p = Payload::new(force_channels(&model, a.force_channels)?, parse_swing(a.swing)?, &model.manifest.standardizer)?;
            Some((levels, p))
        }
    };
    let plan = RobustnessPlan {
        scenarios: Scenario::parse_list(a.scenarios)?,
        sweeps: a.sweeps.iter().map(|s| SweepSpec::parse(s)).collect::<Result<_, _>>()?,
        payload,
        seed: a.seed,
    };
    eprintln!("robustness: {} on {} ({}, {} samples)", model.manifest.model, a.data, a.split, part.len());
    let mut r = robustness::evaluate(&model, &part, &plan, |msg| eprintln!("robustness: {msg}"))?;
    r.data = a.data.to_string();
    r.split = a.split.to_string();
    robustness::write(a.out, &r)?;
    println!(
        "{}: clean accuracy {:.4}; {} scenario results, {} sweep curves{}; report in {}",
        r.model,
        r.clean_accuracy,
        r.scenarios.len(),
        r.sweeps.len(),
        if r.payload.is_some() { ", payload curve" } else { "" },
        a.out.join("report.json").display()
    );
    Ok(())
}
