//! BioTac SP grasp stability set v2 (BiGS V2 / BTS3 V2).
//!
//! `PATH` holds `bts3v2_palm_{down,side,45}.csv` (train objects) and the same names with
//! `_test` (unseen objects). Header `object,slipped,ff_biotac_1..24,mf_biotac_1..24,th_biotac_1..24`;
//! each row is one static reading (a one-step signal of 72 electrodes). Options:
//! `label=slipped|object|palm` (default `slipped`); `split=files` (default: train files vs test
//! files) or `split=pooled` (no own split); `palm=down|45|side` keeps one palm orientation's two
//! files (an object's readings share little across orientations). The object is the group id, so grouped CV never
//! puts one object on both sides. Modalities: the three fingers `ff`, `mf`, `th`.

use super::csvutil::Table;
use crate::dataset::{Dataset, Modality, Partition, Sample, Signal, Target, TaskKind};
use crate::error::{DataError, Result};
use crate::spec::DataSpec;

const PALMS: [&str; 3] = ["down", "45", "side"];
const FINGERS: [&str; 3] = ["ff", "mf", "th"];

/// Loads `bigs2:PATH` (see the module docs for the layout and options).
pub fn load(spec: &DataSpec) -> Result<Dataset> {
    spec.check_options(&super::load_options("bigs2"))?;
    let only_palm = spec.option("palm");
    if let Some(p) = only_palm.filter(|p| !PALMS.contains(p)) {
        return Err(DataError::Spec { spec: spec.raw().into(), msg: format!("palm=`{p}`: expected down, 45 or side") });
    }
    let label = spec.option("label").unwrap_or("slipped");
    if !["slipped", "object", "palm"].contains(&label) {
        return Err(DataError::Spec { spec: spec.raw().into(), msg: format!("label=`{label}`: expected slipped, object or palm") });
    }
    let pooled = match spec.option("split").unwrap_or("files") {
        "files" => false,
        "pooled" => true,
        other => return Err(DataError::Spec { spec: spec.raw().into(), msg: format!("split=`{other}`: expected files or pooled") }),
    };
    let mut rows: Vec<(String, u8, usize, Vec<f32>, Partition)> = Vec::new();
    for (pi, palm) in PALMS.iter().enumerate() {
        if only_palm.is_some_and(|p| p != *palm) {
            continue;
        }
        for (suffix, part) in [("", Partition::Train), ("_test", Partition::Test)] {
            let path = spec.path.join(format!("bts3v2_palm_{palm}{suffix}.csv"));
            if !path.exists() {
                return Err(DataError::format(&path, "missing BiGS V2 file"));
            }
            let t = Table::read(&path)?;
            let obj = t.col("object")?;
            let slip = t.col("slipped")?;
            let mut cols = Vec::new();
            for f in FINGERS {
                for k in 1..=24 {
                    cols.push(t.col(&format!("{f}_biotac_{k}"))?);
                }
            }
            for r in 0..t.rows.len() {
                let s = t.num(r, slip)?;
                if s != 0.0 && s != 1.0 {
                    return Err(DataError::parse(&path, t.rows[r].0, format!("column `slipped`: expected 0 or 1, found {s}")));
                }
                let mut v = Vec::with_capacity(72);
                for &c in &cols {
                    v.push(t.num(r, c)?);
                }
                rows.push((t.cell(r, obj).to_string(), s as u8, pi, v, part));
            }
        }
    }
    let class_names: Vec<String> = match label {
        "slipped" => vec!["stable".into(), "slipped".into()],
        "palm" => PALMS.iter().map(|p| p.to_string()).collect(),
        _ => {
            let mut o: Vec<String> = rows.iter().map(|r| r.0.clone()).collect();
            o.sort();
            o.dedup();
            o
        }
    };
    let samples = rows
        .into_iter()
        .map(|(object, slipped, palm, v, part)| {
            let class = match label {
                "slipped" => slipped as usize,
                "palm" => palm,
                _ => class_names.binary_search(&object).expect("object names collected above"),
            };
            Sample {
                signal: Signal::new(v, 72),
                target: Target::Class(class),
                group: Some(object),
                partition: if pooled { None } else { Some(part) },
                streams: Vec::new(),
            }
        })
        .collect();
    let mut channel_names = Vec::new();
    for f in FINGERS {
        channel_names.extend((1..=24).map(|k| format!("{f}_biotac_{k}")));
    }
    Ok(Dataset {
        name: format!("bigs2-{label}"),
        samples,
        channel_names,
        modalities: FINGERS.iter().enumerate().map(|(i, f)| Modality { name: f.to_string(), channels: (i * 24..(i + 1) * 24).collect() }).collect(),
        class_names,
        task: TaskKind::Classification,
        streams: Vec::new(),
        rate_hz: None,
    })
}
