//! `FORMAT:PATH[?key=value&...]` data specifications.

use crate::error::{DataError, Result};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// The formats a data spec may name, as `FORMAT:PATH`.
pub const FORMATS: &[&str] = &["ts", "npz", "vulpi", "icub", "bigs2", "qcat", "putany", "rosbag"];

/// Options every format takes: `modalities=name:first-last,...` declares modalities;
/// `select=name,...` keeps only the channels of the named modalities (e.g. one sensor alone).
pub const GENERIC_OPTIONS: &[&str] = &["modalities", "select"];

/// A parsed data spec `FORMAT:PATH?key=value&…`.
#[derive(Debug, Clone, PartialEq)]
pub struct DataSpec {
    /// One of [`FORMATS`].
    pub format: String,
    /// The file or folder.
    pub path: PathBuf,
    /// The options after `?`, by key.
    pub options: BTreeMap<String, String>,
    raw: String,
}

impl DataSpec {
    /// Parses `FORMAT:PATH?key=value&…`; an error names what is wrong.
    pub fn parse(spec: &str) -> Result<DataSpec> {
        let err = |msg: String| DataError::Spec { spec: spec.to_string(), msg };
        let (format, rest) = spec.split_once(':').ok_or_else(|| err(format!("expected FORMAT:PATH with FORMAT one of {}", FORMATS.join(", "))))?;
        if !FORMATS.contains(&format) {
            return Err(err(format!("unknown format `{format}`; expected one of {}", FORMATS.join(", "))));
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
            let (k, v) = kv.split_once('=').ok_or_else(|| err(format!("option `{kv}` should be key=value")))?;
            options.insert(k.to_string(), v.to_string());
        }
        Ok(DataSpec { format: format.into(), path: PathBuf::from(path), options, raw: spec.into() })
    }

    /// The option `key`, when given.
    pub fn option(&self, key: &str) -> Option<&str> {
        self.options.get(key).map(|s| s.as_str())
    }

    /// A numeric option, with a clear error when it does not parse.
    pub fn option_parse<T: std::str::FromStr>(&self, key: &str, default: T) -> Result<T> {
        match self.option(key) {
            None => Ok(default),
            Some(v) => v.parse().map_err(|_| DataError::Spec { spec: self.raw.clone(), msg: format!("option `{key}={v}` is not a valid number") }),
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
                    msg: format!("unknown option `{k}` for format {}; known: {}", self.format, all.join(", ")),
                });
            }
        }
        Ok(())
    }

    /// The spec as written.
    pub fn raw(&self) -> &str {
        &self.raw
    }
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
}
