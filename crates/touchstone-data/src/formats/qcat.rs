//! QCAT legged-robot terrain recordings (CSIRO DyRET), in the CSV layout that the
//! `csiro-robotics/deep-terrain-classification` code reads.
//!
//! `PATH` holds `<terrain 0-5>_<speed 1-6>_legSensors_raw.csv` and optionally the matching
//! `_imu.csv`. Force columns are those whose header ends in ` (N)` (`FL_x (N)` .. `BL_z (N)`);
//! IMU columns start with `ang_vel_`, `lin_acc_` or `ori_`. The trial id is column `eval_id`
//! (column 3 in the original files) and time is `time (ms)`. As the reference code does, rows
//! are grouped into trials where `eval_id` changes, and each trial is cut into `steps` equal
//! chunks (default 8) of ⌊shortest trial / steps⌋ rows; each chunk is one sample. IMU rows are
//! resampled onto the force clock of the same trial. Terrains: 0 Concrete, 1 Grass, 2 Gravel,
//! 3 Mulch, 4 Dirt, 5 Sand. The group id is terrain, speed and trial.

use super::csvutil::read_dir_sorted;
use super::csvutil::{resample_linear, Table};
use crate::dataset::{Dataset, Modality, Sample, Signal, Target, TaskKind};
use crate::error::{DataError, Result};
use crate::spec::DataSpec;
use std::collections::BTreeMap;

/// The six terrain classes, in label order.
pub const TERRAINS: [&str; 6] = ["Concrete", "Grass", "Gravel", "Mulch", "Dirt", "Sand"];

/// Loads `qcat:PATH` (see the module docs for the layout and options).
pub fn load(spec: &DataSpec) -> Result<Dataset> {
    spec.check_options(&super::load_options("qcat"))?;
    let steps: usize = spec.option_parse("steps", 8)?;
    let use_imu: bool = spec.option_parse("imu", true)?;
    if steps == 0 {
        return Err(DataError::Spec { spec: spec.raw().into(), msg: "steps must be at least 1".into() });
    }
    let mut files = Vec::new();
    for p in read_dir_sorted(&spec.path)? {
        let Some(name) = p.file_name().and_then(|n| n.to_str()).map(str::to_string) else { continue };
        let Some(stem) = name.strip_suffix("_legSensors_raw.csv") else { continue };
        let mut it = stem.split('_');
        let (Some(t), Some(s), None) = (it.next(), it.next(), it.next()) else { continue };
        let (Ok(terrain), Ok(speed)) = (t.parse::<usize>(), s.parse::<usize>()) else { continue };
        if terrain >= TERRAINS.len() {
            return Err(DataError::format(&p, format!("terrain id {terrain}: expected 0-5")));
        }
        files.push((terrain, speed, p));
    }
    if files.is_empty() {
        return Err(DataError::format(&spec.path, "no <terrain>_<speed>_legSensors_raw.csv files"));
    }
    let mut channel_names: Option<Vec<String>> = None;
    let mut n_force = 0;
    let mut raw_samples = Vec::new();
    for (terrain, speed, raw_p) in files {
        let raw = Table::read(&raw_p)?;
        let force_cols: Vec<usize> = (0..raw.header.len()).filter(|&i| raw.header[i].ends_with(" (N)")).collect();
        if force_cols.is_empty() {
            return Err(DataError::format(&raw_p, "no force columns (headers ending in ` (N)`)"));
        }
        let imu_p = raw_p.with_file_name(format!("{terrain}_{speed}_legSensors_imu.csv"));
        let imu = if use_imu && imu_p.exists() { Some(Table::read(&imu_p)?) } else { None };
        let imu_cols: Vec<usize> = imu
            .as_ref()
            .map(|t| (0..t.header.len()).filter(|&i| ["ang_vel_", "lin_acc_", "ori_"].iter().any(|p| t.header[i].starts_with(p))).collect())
            .unwrap_or_default();
        let mut names: Vec<String> = force_cols.iter().map(|&i| raw.header[i].clone()).collect();
        if let Some(t) = &imu {
            names.extend(imu_cols.iter().map(|&i| t.header[i].clone()));
        }
        match &channel_names {
            None => {
                n_force = force_cols.len();
                channel_names = Some(names)
            }
            Some(prev) if *prev != names => {
                return Err(DataError::format(&raw_p, format!("channels {names:?} differ from the first file's {prev:?}")))
            }
            _ => {}
        }
        let trials = split_trials(&raw)?;
        let imu_trials: BTreeMap<String, (Vec<f32>, Vec<f32>)> = match &imu {
            Some(t) => {
                let tc = t.col("time (ms)")?;
                split_trials(t)?
                    .into_iter()
                    .map(|(id, rows)| {
                        let times = rows.iter().map(|&r| t.num(r, tc)).collect::<Result<Vec<_>>>()?;
                        let mut vals = Vec::with_capacity(rows.len() * imu_cols.len());
                        for &r in &rows {
                            for &c in &imu_cols {
                                vals.push(t.num(r, c)?);
                            }
                        }
                        Ok((id, (times, vals)))
                    })
                    .collect::<Result<_>>()?
            }
            None => BTreeMap::new(),
        };
        let min_len = trials.iter().map(|(_, r)| r.len()).min().unwrap_or(0);
        let chunk = min_len / steps;
        if chunk == 0 {
            return Err(DataError::format(&raw_p, format!("shortest trial has {min_len} rows, fewer than steps={steps}")));
        }
        let tc = raw.col("time (ms)")?;
        for (id, rows) in &trials {
            let times = rows.iter().map(|&r| raw.num(r, tc)).collect::<Result<Vec<_>>>()?;
            let imu_res = match (&imu, imu_trials.get(id)) {
                (Some(_), Some((it, iv))) => Some(resample_linear(it, iv, imu_cols.len(), &times)),
                (Some(_), None) => return Err(DataError::format(&imu_p, format!("has no rows for trial eval_id={id} of {}", raw_p.display()))),
                _ => None,
            };
            for k in 0..steps {
                let mut data = Vec::new();
                for j in k * chunk..(k + 1) * chunk {
                    for &c in &force_cols {
                        data.push(raw.num(rows[j], c)?);
                    }
                    if let Some(v) = &imu_res {
                        data.extend_from_slice(&v[j * imu_cols.len()..(j + 1) * imu_cols.len()]);
                    }
                }
                raw_samples.push((terrain, format!("t{terrain}_s{speed}_trial{id}"), data));
            }
        }
    }
    let channel_names = channel_names.expect("at least one file was read");
    let c = channel_names.len();
    let mut present: Vec<usize> = raw_samples.iter().map(|s| s.0).collect();
    present.sort();
    present.dedup();
    let samples = raw_samples
        .into_iter()
        .map(|(terrain, group, data)| Sample {
            signal: Signal::new(data, c),
            target: Target::Class(present.binary_search(&terrain).expect("collected above")),
            group: Some(group),
            partition: None,
            streams: Vec::new(),
        })
        .collect();
    let mut modalities = vec![Modality { name: "force".into(), channels: (0..n_force).collect() }];
    if c > n_force {
        modalities.push(Modality { name: "imu".into(), channels: (n_force..c).collect() });
    }
    Ok(Dataset {
        name: "qcat".into(),
        samples,
        channel_names,
        modalities,
        class_names: present.iter().map(|&t| TERRAINS[t].to_string()).collect(),
        task: TaskKind::Classification,
        streams: Vec::new(),
        rate_hz: None,
    })
}

/// Consecutive runs of equal `eval_id` (by name, else column 3) → (id, row indices).
fn split_trials(t: &Table) -> Result<Vec<(String, Vec<usize>)>> {
    let col = t.col("eval_id").or_else(|e| if t.header.len() > 3 { Ok(3) } else { Err(e) })?;
    let mut out: Vec<(String, Vec<usize>)> = Vec::new();
    for r in 0..t.rows.len() {
        let id = t.cell(r, col).to_string();
        match out.last_mut() {
            Some((last, rows)) if *last == id => rows.push(r),
            _ => out.push((id, vec![r])),
        }
    }
    Ok(out)
}
