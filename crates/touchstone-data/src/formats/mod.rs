//! One loader per on-disk format. Each documents the exact layout it reads.

pub mod bigs2;
pub mod icub;
pub mod image;
pub mod msgdef;
pub mod npz;
pub mod putany;
pub mod qcat;
pub mod rosbag;
pub mod rosmsg;
pub mod ts;
pub mod vulpi;

mod csvutil;
pub use csvutil::{resample_hold, resample_linear};
mod windows;

use crate::dataset::Dataset;
use crate::error::{DataError, Result};
use crate::spec::DataSpec;

/// The options a format's loader takes besides [`crate::spec::GENERIC_OPTIONS`] (`vulpi:DIR?window=1.5`):
/// what each loader checks a spec against, and what a sweep's grid may vary for that format.
pub fn load_options(format: &str) -> Vec<&'static str> {
    match format {
        "vulpi" => windows::OPTIONS.to_vec(),
        "rosbag" => [&windows::OPTIONS[..], &rosbag::TOPIC_OPTIONS[..]].concat(),
        "npz" => vec!["manifest"],
        "bigs2" => vec!["label", "split", "palm"],
        "qcat" => vec!["steps", "imu"],
        _ => Vec::new(),
    }
}

/// Loads the dataset a spec names, applies `modalities=` / `select=` and validates it. Every
/// error names the file, or the spec (which holds the path) where a check spans the dataset.
pub fn load_spec(spec: &DataSpec) -> Result<Dataset> {
    load_spec_inner(spec).map_err(|e| match e {
        DataError::Invalid(msg) => DataError::Spec { spec: spec.raw().to_string(), msg },
        other => other,
    })
}

fn load_spec_inner(spec: &DataSpec) -> Result<Dataset> {
    if !spec.path.exists() {
        return Err(DataError::format(&spec.path, "no such file or directory"));
    }
    let mut ds = match spec.format.as_str() {
        "ts" => ts::load(spec)?,
        "npz" => npz::load(spec)?,
        "vulpi" => vulpi::load(spec)?,
        "icub" => icub::load(spec)?,
        "bigs2" => bigs2::load(spec)?,
        "qcat" => qcat::load(spec)?,
        "putany" => putany::load(spec)?,
        "rosbag" => rosbag::load(spec)?,
        other => unreachable!("format {other} passed parse()"),
    };
    if let Some(decl) = spec.option("modalities") {
        ds.set_modalities(decl).map_err(|e| DataError::Spec { spec: spec.raw().to_string(), msg: e.to_string() })?;
    }
    if let Some(sel) = spec.option("select") {
        ds = select_modalities(&ds, sel).map_err(|e| DataError::Spec { spec: spec.raw().to_string(), msg: e.to_string() })?;
    }
    ds.validate()?;
    Ok(ds)
}

fn select_modalities(ds: &Dataset, sel: &str) -> Result<Dataset> {
    let mut names = Vec::new();
    for m in sel.split(',').filter(|s| !s.is_empty()) {
        let found = ds.modalities.iter().find(|x| x.name == m).ok_or_else(|| {
            DataError::invalid(format!(
                "select: no modality `{m}` (has: {})",
                ds.modalities.iter().map(|x| x.name.as_str()).collect::<Vec<_>>().join(", ")
            ))
        })?;
        names.extend(found.channels.iter().map(|&c| ds.channel_names[c].clone()));
    }
    crate::transform::select_channels(ds, &names)
}

/// Parses `FORMAT:PATH[?key=value&...]` and loads it.
pub fn load(spec: &str) -> Result<Dataset> {
    load_spec(&DataSpec::parse(spec)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn select_keeps_one_modality() {
        let dir = std::env::temp_dir().join(format!("ts-select-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("s.ts");
        std::fs::write(&p, "@classLabel true a b\n@data\n1,2:3,4:5,6:a\n7,8:9,1:2,3:b\n").unwrap();
        let ds = load(&format!("ts:{}?modalities=x:0-0,y:1-2&select=y", p.display())).unwrap();
        assert_eq!(ds.n_channels(), 2);
        assert_eq!(ds.samples[0].signal.data, vec![3.0, 5.0, 4.0, 6.0]);
        assert_eq!(ds.modalities, vec![crate::Modality { name: "y".into(), channels: vec![0, 1] }]);
        let e = load(&format!("ts:{}?modalities=x:0-0&select=z", p.display())).unwrap_err().to_string();
        assert!(e.contains("no modality `z`"), "{e}");
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn missing_file_names_the_path() {
        let e = load("ts:/definitely/not/here").unwrap_err().to_string();
        assert!(e.contains("/definitely/not/here") && e.contains("no such file"), "{e}");
    }
}
