//! iCub grasp dataset (Soh, Su, Demiris 2012).
//!
//! `PATH` is the dataset folder or its `iCubGraspDataset/` sub-folder, holding
//! `<object>_<trial>.txt`. Line 1 is `-10000`; then each time step is 7 lines of
//! space-separated numbers: 9 joint encoders, 5 per-finger summaries (skipped: they are derived
//! from the taxels), then 12 taxels each of thumb, index, middle, ring and little finger.
//! `full_coke` is excluded, as the dataset's README marks it unreliable. Modalities: `encoders`
//! (9 channels) and `taxels` (60). Each trial is its own group.

use super::csvutil::read_dir_sorted;
use crate::dataset::{Dataset, Modality, Sample, Signal, Target, TaskKind};
use crate::error::{DataError, Result};
use crate::spec::DataSpec;
use std::collections::BTreeMap;
use std::path::Path;

const FINGERS: [&str; 5] = ["thumb", "index", "middle", "ring", "little"];
const BLOCK: [usize; 7] = [9, 5, 12, 12, 12, 12, 12];

/// Loads `icub:PATH` (see the module docs for the layout and options).
pub fn load(spec: &DataSpec) -> Result<Dataset> {
    spec.check_options(&[])?;
    let mut dir = spec.path.clone();
    if dir.join("iCubGraspDataset").is_dir() {
        dir = dir.join("iCubGraspDataset");
    }
    let mut trials: BTreeMap<String, Vec<(u32, std::path::PathBuf)>> = BTreeMap::new();
    for p in read_dir_sorted(&dir)? {
        let Some(stem) = p.file_stem().and_then(|s| s.to_str()).map(str::to_string) else { continue };
        if p.extension().and_then(|e| e.to_str()) != Some("txt") {
            continue;
        }
        let Some((object, trial)) = stem.rsplit_once('_') else { continue };
        let Ok(trial) = trial.parse::<u32>() else { continue };
        if object == "full_coke" {
            continue;
        }
        trials.entry(object.to_string()).or_default().push((trial, p));
    }
    if trials.is_empty() {
        return Err(DataError::format(&dir, "no <object>_<trial>.txt files"));
    }
    let class_names: Vec<String> = trials.keys().cloned().collect();
    let mut samples = Vec::new();
    for (ci, (object, mut files)) in trials.into_iter().enumerate() {
        files.sort();
        for (trial, path) in files {
            samples.push(Sample {
                signal: read_trial(&path)?,
                target: Target::Class(ci),
                group: Some(format!("{object}_{trial}")),
                partition: None,
                streams: Vec::new(),
            });
        }
    }
    let mut channel_names: Vec<String> = (7..16).map(|j| format!("joint_{j}")).collect();
    for f in FINGERS {
        channel_names.extend((1..=12).map(|k| format!("{f}_taxel_{k}")));
    }
    Ok(Dataset {
        name: "icub".into(),
        samples,
        channel_names,
        modalities: vec![
            Modality { name: "encoders".into(), channels: (0..9).collect() },
            Modality { name: "taxels".into(), channels: (9..69).collect() },
        ],
        class_names,
        task: TaskKind::Classification,
        streams: Vec::new(),
        rate_hz: None,
    })
}

fn read_trial(path: &Path) -> Result<Signal> {
    let text = crate::io::read_to_string(path)?;
    let lines: Vec<(usize, &str)> = text.lines().enumerate().map(|(i, l)| (i + 1, l.trim())).filter(|(_, l)| !l.is_empty()).collect();
    let Some(((_, first), body)) = lines.split_first() else {
        return Err(DataError::format(path, "empty file"));
    };
    if first.parse::<f32>().ok() != Some(-10000.0) {
        return Err(DataError::parse(path, 1, format!("expected the marker `-10000`, found `{first}`")));
    }
    if body.is_empty() || body.len() % 7 != 0 {
        let line = body.last().map(|l| l.0).unwrap_or(1);
        return Err(DataError::parse(
            path,
            line,
            format!("{} data lines: expected whole blocks of 7 lines per time step (truncated file?)", body.len()),
        ));
    }
    let mut data = Vec::with_capacity(body.len() / 7 * 69);
    for block in body.chunks(7) {
        for (k, (line, text)) in block.iter().enumerate() {
            let vals: Vec<f32> = text
                .split_whitespace()
                .map(|v| {
                    v.parse::<f32>()
                        .ok()
                        .filter(|x| x.is_finite())
                        .ok_or_else(|| DataError::parse(path, *line, format!("`{v}` is not a finite number")))
                })
                .collect::<Result<_>>()?;
            if vals.len() != BLOCK[k] {
                return Err(DataError::parse(
                    path,
                    *line,
                    format!("line {} of a time-step block has {} values, expected {}", k + 1, vals.len(), BLOCK[k]),
                ));
            }
            if k != 1 {
                data.extend(vals);
            }
        }
    }
    Ok(Signal::new(data, 69))
}
