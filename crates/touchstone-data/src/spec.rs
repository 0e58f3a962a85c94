//! `FORMAT:PATH[?key=value&...]` data specifications.

use crate::dataset::Dataset;
use crate::error::{DataError, Result};
use crate::formats;
use std::collections::BTreeMap;
use std::path::PathBuf;

pub const FORMATS: &[&str] = &["ts", "npz", "vulpi", "icub", "bigs2", "qcat", "putany"];

/// Options every format takes: `modalities=name:first-last,...` declares modalities;
/// `select=name,...` keeps only the channels of the named modalities (e.g. one sensor alone).
pub const GENERIC_OPTIONS: &[&str] = &["modalities", "select"];

#[derive(Debug, Clone, PartialEq)]
pub struct DataSpec {
    pub format: String,
    pub path: PathBuf,
    pub options: BTreeMap<String, String>,
    raw: String,
}

impl DataSpec {
    pub fn parse(spec: &str) -> Result<DataSpec> {
        let err = |msg: String| DataError::Spec { spec: spec.to_string(), msg };
        let (format, rest) = spec.split_once(':').ok_or_else(|| {
            err(format!("expected FORMAT:PATH with FORMAT one of {}", FORMATS.join(", ")))
        })?;
        if !FORMATS.contains(&format) {
            return Err(err(format!(
                "unknown format `{format}`; expected one of {}",
                FORMATS.join(", ")
            )));
        }
        let (path, query) = match rest.split_once('?') {
            Some((p, q)) => (p, q),
            None => (rest, ""),
        };
        if path.is_empty() {
            return Err(err("the path is empty".into()));
        }
        let mut options = BTreeMap::new();
        for kv in query.split('&').filter(|s| !s.is_empty()) {
            let (k, v) = kv
                .split_once('=')
                .ok_or_else(|| err(format!("option `{kv}` should be key=value")))?;
            options.insert(k.to_string(), v.to_string());
        }
        Ok(DataSpec { format: format.into(), path: PathBuf::from(path), options, raw: spec.into() })
    }

    pub fn option(&self, key: &str) -> Option<&str> {
        self.options.get(key).map(|s| s.as_str())
    }

    /// A numeric option, with a clear error when it does not parse.
    pub fn option_parse<T: std::str::FromStr>(&self, key: &str, default: T) -> Result<T> {
        match self.option(key) {
            None => Ok(default),
            Some(v) => v.parse().map_err(|_| DataError::Spec {
                spec: self.raw.clone(),
                msg: format!("option `{key}={v}` is not a valid number"),
            }),
        }
    }

    /// Fails on options that the format does not know, so a typo is not silently ignored.
    pub fn check_options(&self, known: &[&str]) -> Result<()> {
        for k in self.options.keys() {
            if !known.contains(&k.as_str()) && !GENERIC_OPTIONS.contains(&k.as_str()) {
                let mut all: Vec<&str> = known.to_vec();
                all.extend(GENERIC_OPTIONS);
                return Err(DataError::Spec {
                    spec: self.raw.clone(),
                    msg: format!(
                        "unknown option `{k}` for format {}; known: {}",
                        self.format,
                        all.join(", ")
                    ),
                });
            }
        }
        Ok(())
    }

    pub fn raw(&self) -> &str {
        &self.raw
    }

    /// Loads the dataset, applies `modalities=` and validates it.
    pub fn load(&self) -> Result<Dataset> {
        if !self.path.exists() {
            return Err(DataError::format(&self.path, "no such file or directory"));
        }
        let mut ds = match self.format.as_str() {
            "ts" => formats::ts::load(self)?,
            "npz" => formats::npz::load(self)?,
            "vulpi" => formats::vulpi::load(self)?,
            "icub" => formats::icub::load(self)?,
            "bigs2" => formats::bigs2::load(self)?,
            "qcat" => formats::qcat::load(self)?,
            "putany" => formats::putany::load(self)?,
            other => unreachable!("format {other} passed parse()"),
        };
        if let Some(decl) = self.option("modalities") {
            ds.set_modalities(decl).map_err(|e| DataError::Spec {
                spec: self.raw.clone(),
                msg: e.to_string(),
            })?;
        }
        if let Some(sel) = self.option("select") {
            ds = select_modalities(&ds, sel).map_err(|e| DataError::Spec { spec: self.raw.clone(), msg: e.to_string() })?;
        }
        ds.validate()?;
        Ok(ds)
    }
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

pub fn load(spec: &str) -> Result<Dataset> {
    DataSpec::parse(spec)?.load()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_format_path_and_options() {
        let s = DataSpec::parse("ts:../x/BasicMotions?modalities=acc:0-2,gyro:3-5&label=a").unwrap();
        assert_eq!(s.format, "ts");
        assert_eq!(s.path, PathBuf::from("../x/BasicMotions"));
        assert_eq!(s.option("modalities"), Some("acc:0-2,gyro:3-5"));
        assert_eq!(s.option("label"), Some("a"));
    }

    #[test]
    fn rejects_unknown_format_and_missing_colon() {
        let e = DataSpec::parse("csv:foo").unwrap_err().to_string();
        assert!(e.contains("unknown format `csv`"), "{e}");
        let e = DataSpec::parse("foo").unwrap_err().to_string();
        assert!(e.contains("FORMAT:PATH"), "{e}");
        let e = DataSpec::parse("ts:a?label").unwrap_err().to_string();
        assert!(e.contains("key=value"), "{e}");
    }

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
