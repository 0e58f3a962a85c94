//! UEA/UCR/TSER `.ts` files (sktime/aeon format).
//!
//! A spec path is either one `.ts` file or a directory `NAME/` holding `NAME_TRAIN.ts` and
//! `NAME_TEST.ts` (the archive's own split). Header lines `@key value` (case-insensitive) come
//! before `@data`; each data line is one case, dimensions separated by `:`, values by `,`, the
//! class label or regression target last. Missing values (`?`, `NaN`) are **rejected** with the
//! line and dimension: every model here needs complete signals, so impute them before loading.

use crate::dataset::{Dataset, Partition, Sample, Signal, Target, TaskKind};
use crate::error::{DataError, Result};
use crate::spec::DataSpec;
use std::path::{Path, PathBuf};

/// Loads `ts:FILE` (a UEA/UCR `.ts` file; see the module docs for the options).
pub fn load(spec: &DataSpec) -> Result<Dataset> {
    spec.check_options(&[])?;
    let path = &spec.path;
    if path.is_dir() {
        let name =
            path.file_name().map(|n| n.to_string_lossy().into_owned()).ok_or_else(|| DataError::format(path, "cannot name the dataset directory"))?;
        let train_p = path.join(format!("{name}_TRAIN.ts"));
        let test_p = path.join(format!("{name}_TEST.ts"));
        if !train_p.exists() {
            return Err(DataError::format(path, format!("expected {name}_TRAIN.ts (and {name}_TEST.ts) in this directory")));
        }
        let train = parse_file(&train_p)?;
        let mut ds = train.into_dataset(&name, Some(Partition::Train), None)?;
        if test_p.exists() {
            let test = parse_file(&test_p)?;
            let before = ds.clone();
            let t = test.into_dataset(&name, Some(Partition::Test), Some(&before))?;
            ds.samples.extend(t.samples);
        }
        Ok(ds)
    } else {
        let name = path.file_stem().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "ts".into());
        parse_file(path)?.into_dataset(&name, None, None)
    }
}

struct Parsed {
    path: PathBuf,
    classes: Option<Vec<String>>,
    regression: bool,
    cases: Vec<(usize, Signal, String)>, // (line, signal, label/target text)
}

fn parse_file(path: &Path) -> Result<Parsed> {
    let text = crate::io::read_to_string(path)?;
    let mut classes = None;
    let mut regression = false;
    let mut dims_decl: Option<usize> = None;
    // `@seriesLength N` (with `@equalLength true`, or alone) promises N values per dimension.
    let (mut length_decl, mut equal_length): (Option<(usize, usize)>, Option<bool>) = (None, None);
    let mut in_data = false;
    let mut cases = Vec::new();
    let mut dims_seen: Option<usize> = None;
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        if !in_data {
            if !line.starts_with('@') {
                return Err(DataError::parse(path, line_no, "expected an @header line before @data"));
            }
            let mut parts = line.split_whitespace();
            let key = parts.next().unwrap_or("").to_ascii_lowercase();
            let args: Vec<&str> = parts.collect();
            match key.as_str() {
                "@data" => in_data = true,
                "@classlabel" if args.first().map(|s| s.eq_ignore_ascii_case("true")) == Some(true) => {
                    if args.len() < 2 {
                        return Err(DataError::parse(path, line_no, "@classLabel true lists no labels"));
                    }
                    classes = Some(args[1..].iter().map(|s| s.to_string()).collect());
                }
                "@targetlabel" => regression = args.first().map(|s| s.eq_ignore_ascii_case("true")) == Some(true),
                "@serieslength" => {
                    let n =
                        args.first().and_then(|s| s.parse().ok()).ok_or_else(|| DataError::parse(path, line_no, "@seriesLength needs a number"))?;
                    length_decl = Some((n, line_no));
                }
                "@equallength" => equal_length = args.first().map(|s| s.eq_ignore_ascii_case("true")),
                "@dimensions" => {
                    dims_decl =
                        Some(args.first().and_then(|s| s.parse().ok()).ok_or_else(|| DataError::parse(path, line_no, "@dimensions needs a number"))?)
                }
                _ => {}
            }
            continue;
        }
        let fields: Vec<&str> = line.split(':').collect();
        let has_label = classes.is_some() || regression;
        if has_label && fields.len() < 2 {
            return Err(DataError::parse(path, line_no, "expected dimensions followed by `:label`"));
        }
        let (dims, label) =
            if has_label { (&fields[..fields.len() - 1], fields[fields.len() - 1].trim().to_string()) } else { (&fields[..], String::new()) };
        let n_dims = dims.len();
        if let Some(d) = dims_decl.or(dims_seen) {
            if d != n_dims {
                return Err(DataError::parse(path, line_no, format!("case has {n_dims} dimensions, expected {d}")));
            }
        }
        dims_seen = Some(n_dims);
        let mut cols: Vec<Vec<f32>> = Vec::with_capacity(n_dims);
        for (d, dim) in dims.iter().enumerate() {
            let mut col = Vec::new();
            for (j, v) in dim.split(',').enumerate() {
                let v = v.trim();
                if v == "?" || v.eq_ignore_ascii_case("nan") {
                    return Err(DataError::parse(
                        path,
                        line_no,
                        format!("missing value `{v}` in dimension {d} at position {j}: missing values are not supported, impute them first"),
                    ));
                }
                let x: f32 = v.parse().map_err(|_| {
                    DataError::parse(path, line_no, format!("dimension {d}, position {j}: `{}` is not a number", crate::io::excerpt(v, 40)))
                })?;
                if !x.is_finite() {
                    return Err(DataError::parse(path, line_no, format!("dimension {d}, position {j}: non-finite value `{v}`")));
                }
                col.push(x);
            }
            if let Some(first) = cols.first() {
                if first.len() != col.len() {
                    return Err(DataError::parse(
                        path,
                        line_no,
                        format!("dimension {d} has {} values but dimension 0 has {}", col.len(), first.len()),
                    ));
                }
            }
            cols.push(col);
        }
        let len = cols[0].len();
        if let (Some((want, at)), false) = (length_decl, equal_length == Some(false)) {
            if len != want {
                return Err(DataError::parse(
                    path,
                    line_no,
                    format!("case has {len} values per dimension, but line {at} declares @seriesLength {want}"),
                ));
            }
        }
        let mut data = Vec::with_capacity(len * n_dims);
        for t in 0..len {
            for col in &cols {
                data.push(col[t]);
            }
        }
        cases.push((line_no, Signal::new(data, n_dims), label));
    }
    if !in_data {
        return Err(DataError::format(path, "no @data line: not a .ts file"));
    }
    if cases.is_empty() {
        return Err(DataError::format(path, "no cases after @data"));
    }
    Ok(Parsed { path: path.to_path_buf(), classes, regression, cases })
}

impl Parsed {
    fn into_dataset(self, name: &str, part: Option<Partition>, like: Option<&Dataset>) -> Result<Dataset> {
        let channels = self.cases[0].1.channels;
        let (task, class_names) = match (&self.classes, self.regression) {
            (_, true) => (TaskKind::Regression, Vec::new()),
            (Some(c), false) => (TaskKind::Classification, c.clone()),
            (None, false) => return Err(DataError::format(&self.path, "no @classLabel or @targetLabel: the file has no targets")),
        };
        if let Some(dup) = class_names.iter().enumerate().find(|(i, c)| class_names[..*i].contains(c)).map(|(_, c)| c) {
            return Err(DataError::format(&self.path, format!("@classLabel lists `{dup}` twice: class names must be distinct")));
        }
        if let Some(like) = like {
            if like.task != task {
                return Err(DataError::format(&self.path, format!("its targets are {task:?} but the TRAIN file's are {:?}", like.task)));
            }
            if like.n_channels() != channels {
                return Err(DataError::format(&self.path, format!("has {channels} dimensions but the TRAIN file has {}", like.n_channels())));
            }
        }
        let class_names = like.map(|l| l.class_names.clone()).unwrap_or(class_names);
        let mut samples = Vec::with_capacity(self.cases.len());
        for (line, signal, label) in self.cases {
            let target = match task {
                TaskKind::Regression => Target::Real(
                    label
                        .parse()
                        .map_err(|_| DataError::parse(&self.path, line, format!("target `{}` is not a number", crate::io::excerpt(&label, 40))))?,
                ),
                _ => Target::Class(class_names.iter().position(|c| *c == label).ok_or_else(|| {
                    DataError::parse(
                        &self.path,
                        line,
                        format!("label `{}` is not among the declared classes {:?}", crate::io::excerpt(&label, 40), class_names),
                    )
                })?),
            };
            samples.push(Sample { signal, target, group: None, partition: part, streams: Vec::new() });
        }
        Ok(Dataset {
            name: name.to_string(),
            samples,
            channel_names: (0..channels).map(|c| format!("dim_{c}")).collect(),
            modalities: Vec::new(),
            class_names,
            task,
            streams: Vec::new(),
            rate_hz: None,
        })
    }
}
