//! The generic format users convert their own recordings to.
//!
//! A NumPy `.npz` with arrays `x` `[N, T, C]` (float32 or float64), `y` (`[N]` integer class
//! indices or float targets, or `[N, L]` 0/1 multi-label indicators), and optionally `groups`
//! `[N]` (integers: run/trial/object ids), `split` `[N]` (0 = train, 1 = test) and `lengths`
//! `[N]` (true lengths when `x` is padded). Names come from a TOML manifest beside it
//! (`data.npz` → `data.toml`, or `?manifest=FILE`):
//!
//! ```toml
//! name = "my-terrain"
//! task = "classification"        # or "regression", "multilabel"
//! channels = ["Fx", "Fy", "Fz", "Tx", "Ty", "Tz"]
//! classes = ["grass", "sand"]
//! [[modalities]]
//! name = "force"
//! channels = ["Fx", "Fy", "Fz"]  # names or indices
//! ```
//!
//! Optional: `group_names` (the name of each integer in `groups`, e.g. the object shape), a
//! free-form `[simulation]` table (how the data were made: every randomised parameter and range)
//! and image modalities, one PNG per sample (see [`ManifestImages`]):
//!
//! ```toml
//! [[images]]
//! name = "camera"
//! list = "camera.txt"   # one path per line, or files = ["img/0.png", ...]
//! ```

use crate::dataset::MAX_UNNAMED_CLASSES;
use crate::dataset::{Dataset, Modality, Partition, Sample, Signal, Target, TaskKind};
use crate::error::{DataError, Result};
use crate::spec::DataSpec;
use ndarray::{Array1, Array2, Array3};
use ndarray_npy::NpzReader;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// `manifest.toml` beside `data.npz`: what the arrays mean.
#[derive(Debug, Default, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// The dataset's name (default: the folder's).
    pub name: Option<String>,
    /// Classification (default when `y` holds integers) or regression.
    pub task: Option<TaskKind>,
    /// Channel names (default `ch0`, `ch1`, …).
    pub channels: Option<Vec<String>>,
    /// Class names (default `0`, `1`, …).
    pub classes: Option<Vec<String>>,
    /// Named groups of channels.
    #[serde(default)]
    pub modalities: Vec<ManifestModality>,
    /// Names of the group ids in `groups` (`groups[i]` indexes this list).
    pub group_names: Option<Vec<String>>,
    /// Provenance of generated data; not interpreted by the loader.
    pub simulation: Option<toml::Value>,
    /// Image modalities: one PNG per sample, in sample order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub images: Vec<ManifestImages>,
}

/// `[[images]] name = "camera"` with `files = ["img/0.png", …]` or `list = "images.txt"` (one
/// path per line); paths are relative to the manifest's folder.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManifestImages {
    /// The image modality's name.
    pub name: String,
    /// One path per sample.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub files: Vec<String>,
    /// A text file with one path per line, instead of `files`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub list: Option<String>,
}

/// One `[[modalities]]` table of the manifest.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ManifestModality {
    /// The modality's name.
    pub name: String,
    /// Its channels, by index or by name.
    pub channels: Vec<ChannelRef>,
}

/// A channel named in the manifest: by index or by name.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ChannelRef {
    /// Position in the channel list.
    Index(usize),
    /// A channel name.
    Name(String),
}

/// Checks every `.npy` member's header against its stored size before anything is read: ndarray-npy
/// allocates what the header's shape asks for, so a header claiming (10^12, 50, 6) would try to
/// allocate 1.2 PB, and a wrong byte count surfaced as a misleading descriptor error.
fn check_npy_sizes(path: &Path) -> Result<()> {
    use std::io::Read;
    let (file, _) = crate::io::open_regular(path, crate::io::max_input_bytes())?;
    let mut zip = zip::ZipArchive::new(file).map_err(|e| DataError::format(path, format!("not a valid .npz (zip) file: {e}")))?;
    // What the members inflate to, as the archive declares it, bounded before anything is
    // decompressed: a 4 MB archive can declare (and hold) 4 GB of zeros.
    let mut inflated = 0u64;
    for i in 0..zip.len() {
        let member = zip.by_index_raw(i).map_err(|e| DataError::format(path, format!("corrupt .npz: {e}")))?;
        inflated = inflated.saturating_add(member.size());
    }
    let limit = crate::io::max_input_bytes();
    if inflated > limit {
        return Err(DataError::format(
            path,
            format!("its members inflate to {inflated} bytes, above the {limit}-byte input limit (TOUCHSTONE_MAX_INPUT_GIB raises it)"),
        ));
    }
    crate::io::check_allocation(path, inflated, "inflating its members")?;
    for i in 0..zip.len() {
        let mut member = zip.by_index(i).map_err(|e| DataError::format(path, format!("corrupt .npz: {e}")))?;
        let name = member.name().to_string();
        if !name.ends_with(".npy") {
            continue;
        }
        let stored = member.size();
        let mut head = vec![0u8; 10];
        member.read_exact(&mut head).map_err(|_| DataError::format(path, format!("{name}: too short for a .npy header")))?;
        if &head[..6] != b"\x93NUMPY" {
            return Err(DataError::format(path, format!("{name}: not a .npy array (no \\x93NUMPY magic)")));
        }
        // Version 1 has a 2-byte header length, versions 2 and 3 a 4-byte one.
        let (prefix, len) = match head[6] {
            1 => (10u64, u16::from_le_bytes([head[8], head[9]]) as u64),
            _ => {
                let mut more = [0u8; 2];
                member.read_exact(&mut more).map_err(|_| DataError::format(path, format!("{name}: truncated .npy header")))?;
                (12u64, u32::from_le_bytes([head[8], head[9], more[0], more[1]]) as u64)
            }
        };
        if prefix + len > stored || len > 1 << 20 {
            return Err(DataError::format(path, format!("{name}: header of {len} bytes does not fit the {stored}-byte member")));
        }
        let mut dict = vec![0u8; len as usize];
        member.read_exact(&mut dict).map_err(|_| DataError::format(path, format!("{name}: truncated .npy header")))?;
        let dict = String::from_utf8_lossy(&dict);
        let Some(bytes) = npy_payload_bytes(&dict) else { continue }; // an unusual header: ndarray-npy judges it
        let payload = stored - prefix - len;
        if bytes != Some(payload) {
            return Err(DataError::format(
                path,
                format!(
                    "{name}: its header ({}) describes {} bytes of data but the member holds {payload}",
                    dict.trim().trim_end_matches(','),
                    bytes.map_or("more than 2^64".to_string(), |b| b.to_string())
                ),
            ));
        }
    }
    Ok(())
}

/// The data size a `.npy` header dictionary describes: item size × the product of the shape.
/// `None`: not understood here (left to ndarray-npy); `Some(None)`: beyond 2^64 bytes.
fn npy_payload_bytes(dict: &str) -> Option<Option<u64>> {
    let descr = dict.split("'descr':").nth(1)?.trim_start().trim_start_matches('\'');
    let item: u64 = descr.get(2..)?.split(|c: char| !c.is_ascii_digit()).next()?.parse().ok()?;
    let shape = dict.split("'shape':").nth(1)?.trim_start().strip_prefix('(')?.split(')').next()?;
    let mut bytes = Some(item);
    for d in shape.split(',').map(str::trim).filter(|d| !d.is_empty()) {
        let d: u64 = d.parse().ok()?;
        bytes = bytes.and_then(|b| b.checked_mul(d));
    }
    Some(bytes)
}

/// Loads `npz:DIR` (`DIR/data.npz` and its `manifest.toml`).
pub fn load(spec: &DataSpec) -> Result<Dataset> {
    spec.check_options(&super::load_options("npz"))?;
    let dir_form = spec.path.is_dir();
    let path = &if dir_form { spec.path.join(DATA_FILE) } else { spec.path.clone() };
    let manifest_path: PathBuf = match spec.option("manifest") {
        Some(m) => PathBuf::from(m),
        None => path.with_extension("toml"),
    };
    if dir_form && !path.exists() {
        return Err(DataError::format(path, format!("directory {} has no {DATA_FILE}", spec.path.display())));
    }
    let manifest = if manifest_path.exists() {
        let text = crate::io::read_text(&manifest_path, crate::io::MAX_TEXT_BYTES)?;
        toml::from_str::<Manifest>(&text).map_err(|e| toml_error(&manifest_path, &text, &e))?
    } else if spec.option("manifest").is_some() {
        return Err(DataError::format(&manifest_path, "manifest not found"));
    } else {
        Manifest::default()
    };
    check_npy_sizes(path)?;
    let (file, _) = crate::io::open_regular(path, crate::io::max_input_bytes())?;
    let mut npz = NpzReader::new(file).map_err(|e| DataError::format(path, format!("not a valid .npz (zip) file: {e}")))?;
    let names = npz.names().map_err(|e| DataError::format(path, format!("corrupt .npz: {e}")))?;
    for required in ["x", "y"] {
        if !names.iter().any(|n| n == required) {
            return Err(DataError::format(path, format!("missing array `{required}` (found: {})", names.join(", "))));
        }
    }
    let x: Array3<f32> = match npz.by_name::<ndarray::OwnedRepr<f32>, ndarray::Ix3>("x") {
        Ok(a) => a,
        Err(_) => npz
            .by_name::<ndarray::OwnedRepr<f64>, ndarray::Ix3>("x")
            .map(|a| a.mapv(|v| v as f32))
            .map_err(|e| DataError::format(path, format!("array `x`: expected float32/float64 of shape [N, T, C]: {e}")))?,
    };
    let (n, t, c) = x.dim();
    if n == 0 || t == 0 || c == 0 {
        return Err(DataError::format(path, format!("array `x` has shape [{n}, {t}, {c}]: no samples, steps or channels")));
    }
    let y = read_targets(&mut npz, path)?;
    let y_len = match &y {
        Targets::Ints(v) => v.len(),
        Targets::Floats(v) => v.len(),
        Targets::Multi(m) => m.nrows(),
    };
    if y_len != n {
        return Err(DataError::format(path, format!("`y` has {y_len} entries but `x` has {n} samples")));
    }
    let optional_ints = |npz: &mut NpzReader<std::fs::File>, name: &str| -> Result<Option<Vec<i64>>> {
        if !names.iter().any(|k| k == name) {
            return Ok(None);
        }
        let v = read_int_vec(npz, name).map_err(|e| DataError::format(path, format!("array `{name}`: {e}")))?;
        if v.len() != n {
            return Err(DataError::format(path, format!("`{name}` has {} entries but `x` has {n} samples", v.len())));
        }
        Ok(Some(v))
    };
    let groups = optional_ints(&mut npz, "groups")?;
    let split = optional_ints(&mut npz, "split")?;
    let lengths = optional_ints(&mut npz, "lengths")?;

    let task = manifest.task.unwrap_or(match &y {
        Targets::Ints(_) => TaskKind::Classification,
        Targets::Floats(_) => TaskKind::Regression,
        Targets::Multi(_) => TaskKind::MultiLabel,
    });
    // Class names beside real-valued targets: one of the two is a mistake, and guessing
    // regression would silently train the wrong kind of model.
    if task == TaskKind::Regression && manifest.classes.is_some() {
        let why = if manifest.task.is_some() { "task = \"regression\"" } else { "`y` holds floats (regression targets)" };
        return Err(DataError::format(
            &manifest_path,
            format!("lists classes but {why}: store `y` as integer class indices for classification, or drop `classes` for regression"),
        ));
    }
    if let (Targets::Multi(m), Some(cl)) = (&y, &manifest.classes) {
        if m.ncols() != cl.len() {
            return Err(DataError::format(
                &manifest_path,
                format!("lists {} labels but `y` has {} label columns ([N, L] with L = one per label)", cl.len(), m.ncols()),
            ));
        }
    }
    let channel_names = match &manifest.channels {
        Some(ch) if ch.len() != c => return Err(DataError::format(&manifest_path, format!("lists {} channels but `x` has {c}", ch.len()))),
        Some(ch) => ch.clone(),
        None => (0..c).map(|i| format!("ch_{i}")).collect(),
    };
    let mut samples = Vec::with_capacity(n);
    let mut max_class = 0usize;
    for i in 0..n {
        let len = match &lengths {
            Some(l) if l[i] < 1 || l[i] as usize > t => return Err(DataError::format(path, format!("`lengths[{i}]` = {} is outside 1..={t}", l[i]))),
            Some(l) => l[i] as usize,
            None => t,
        };
        let data: Vec<f32> = x.slice(ndarray::s![i, ..len, ..]).iter().copied().collect();
        let target = match (&y, task) {
            (Targets::Ints(v), TaskKind::Classification) => {
                if v[i] < 0 {
                    return Err(DataError::format(path, format!("`y[{i}]` = {} is a negative class index", v[i])));
                }
                max_class = max_class.max(v[i] as usize);
                Target::Class(v[i] as usize)
            }
            (Targets::Ints(v), TaskKind::Regression) => Target::Real(v[i] as f32),
            (Targets::Floats(v), TaskKind::Regression) => Target::Real(v[i] as f32),
            (Targets::Multi(m), TaskKind::MultiLabel) => {
                max_class = max_class.max(m.ncols().saturating_sub(1));
                Target::MultiLabel((0..m.ncols()).filter(|&j| m[[i, j]] != 0).collect())
            }
            (_, task) => return Err(DataError::format(path, format!("`y` does not fit the manifest's task {task:?}"))),
        };
        let partition = match &split {
            Some(s) => Some(match s[i] {
                0 => Partition::Train,
                1 => Partition::Test,
                v => return Err(DataError::format(path, format!("`split[{i}]` = {v}: expected 0 (train) or 1 (test)"))),
            }),
            None => None,
        };
        samples.push(Sample {
            signal: Signal::new(data, c),
            target,
            group: match (&groups, &manifest.group_names) {
                (Some(g), Some(names)) => Some(usize::try_from(g[i]).ok().and_then(|k| names.get(k)).cloned().ok_or_else(|| {
                    DataError::format(&manifest_path, format!("`groups[{i}]` = {} has no entry in `group_names` ({} names)", g[i], names.len()))
                })?),
                (Some(g), None) => Some(g[i].to_string()),
                (None, _) => None,
            },
            partition,
            streams: Vec::new(),
        });
    }
    if manifest.classes.is_none() && task != TaskKind::Regression && max_class >= MAX_UNNAMED_CLASSES {
        return Err(DataError::format(
            path,
            format!("`y` uses class index {max_class}: without a `classes` list in data.toml at most {MAX_UNNAMED_CLASSES} classes are numbered"),
        ));
    }
    let class_names = match (&manifest.classes, task) {
        (_, TaskKind::Regression) => Vec::new(),
        (Some(cl), _) if cl.len() <= max_class => {
            return Err(DataError::format(&manifest_path, format!("lists {} classes but `y` uses class index {max_class}", cl.len())))
        }
        (Some(cl), _) => cl.clone(),
        (None, _) => (0..=max_class).map(|k| k.to_string()).collect(),
    };
    let modalities = manifest
        .modalities
        .iter()
        .map(|m| {
            let channels = m
                .channels
                .iter()
                .map(|r| match r {
                    ChannelRef::Index(i) => Ok(*i),
                    ChannelRef::Name(s) => channel_names
                        .iter()
                        .position(|c| c == s)
                        .ok_or_else(|| DataError::format(&manifest_path, format!("modality `{}` names unknown channel `{s}`", m.name))),
                })
                .collect::<Result<Vec<_>>>()?;
            Ok(Modality { name: m.name.clone(), channels })
        })
        .collect::<Result<Vec<_>>>()?;
    // Image modalities: the streams of the samples.
    let base = manifest_path.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut streams = Vec::new();
    for im in &manifest.images {
        let files: Vec<String> = match (&im.list, im.files.is_empty()) {
            (Some(list), true) => {
                let lp = base.join(list);
                crate::io::read_text(&lp, crate::io::MAX_TEXT_BYTES)?.lines().map(str::trim).filter(|l| !l.is_empty()).map(String::from).collect()
            }
            (None, false) => im.files.clone(),
            _ => return Err(DataError::format(&manifest_path, format!("image modality `{}`: give either `files` or `list`", im.name))),
        };
        if files.len() != n {
            return Err(DataError::format(
                &manifest_path,
                format!("image modality `{}` lists {} images but `x` has {n} samples", im.name, files.len()),
            ));
        }
        let (shape, names, pixels) = super::image::read_all(&base, &files, &im.name)?;
        for (s, p) in samples.iter_mut().zip(pixels) {
            s.streams.push(p);
        }
        streams.push(crate::dataset::Stream { name: im.name.clone(), channel_names: names, rate_hz: None, image: Some(shape) });
    }
    Ok(Dataset {
        name: manifest.name.clone().unwrap_or_else(|| path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "npz".into())),
        samples,
        channel_names,
        modalities,
        class_names,
        task,
        streams,
        rate_hz: None,
    })
}

/// The array file inside a dataset directory (`npz:DIR`); the manifest is `data.toml` beside it.
pub const DATA_FILE: &str = "data.npz";

/// What [`write()`] stores as `y`.
pub enum WriteTargets<'a> {
    /// Class indices, one per sample.
    Classes(&'a [i64]),
    /// Real values, one per sample.
    Reals(&'a [f32]),
    /// `[N, L]` 0/1 label indicators (multi-label).
    Labels(&'a Array2<u8>),
}

/// Writes a dataset directory (`DIR/data.npz` + `DIR/data.toml`) readable as `npz:DIR`.
/// Each file is written to a temporary sibling and renamed, arrays first, so a crash leaves either
/// the previous dataset or the new one.
pub fn write(dir: &Path, x: &Array3<f32>, y: WriteTargets<'_>, groups: Option<&[i64]>, manifest: &Manifest) -> Result<()> {
    use ndarray_npy::NpzWriter;
    let n = x.dim().0;
    let y_len = match &y {
        WriteTargets::Classes(v) => v.len(),
        WriteTargets::Reals(v) => v.len(),
        WriteTargets::Labels(a) => a.nrows(),
    };
    if y_len != n || groups.is_some_and(|g| g.len() != n) {
        return Err(DataError::invalid(format!("dataset write: {n} samples but {y_len} targets / {:?} groups", groups.map(|g| g.len()))));
    }
    let npz_path = dir.join(DATA_FILE);
    crate::io::with_temp_then_rename(&npz_path, |tmp| -> Result<()> {
        let file = std::fs::File::create(tmp).map_err(|e| DataError::io(tmp, e))?;
        let mut w = NpzWriter::new(std::io::BufWriter::new(file));
        let err = |e: ndarray_npy::WriteNpzError| DataError::format(tmp, format!("writing .npz: {e}"));
        w.add_array("x", x).map_err(err)?;
        match y {
            WriteTargets::Classes(v) => w.add_array("y", &Array1::from(v.to_vec())).map_err(err)?,
            WriteTargets::Reals(v) => w.add_array("y", &Array1::from(v.to_vec())).map_err(err)?,
            WriteTargets::Labels(a) => w.add_array("y", a).map_err(err)?,
        }
        if let Some(g) = groups {
            w.add_array("groups", &Array1::from(g.to_vec())).map_err(err)?;
        }
        let file = w.finish().map_err(err)?.into_inner().map_err(|e| DataError::io(tmp, e.into_error()))?;
        file.sync_all().map_err(|e| DataError::io(tmp, e))
    })?;
    let text = toml::to_string_pretty(manifest).map_err(|e| DataError::invalid(format!("manifest: {e}")))?;
    crate::io::write_atomic(&npz_path.with_extension("toml"), text.as_bytes())
}

enum Targets {
    Ints(Vec<i64>),
    Floats(Vec<f64>),
    Multi(Array2<u8>),
}

fn read_targets(npz: &mut NpzReader<std::fs::File>, path: &Path) -> Result<Targets> {
    if let Ok(v) = read_int_vec(npz, "y") {
        return Ok(Targets::Ints(v));
    }
    if let Ok(a) = npz.by_name::<ndarray::OwnedRepr<f64>, ndarray::Ix1>("y") {
        return Ok(Targets::Floats(a.to_vec()));
    }
    if let Ok(a) = npz.by_name::<ndarray::OwnedRepr<f32>, ndarray::Ix1>("y") {
        return Ok(Targets::Floats(a.iter().map(|&v| v as f64).collect()));
    }
    macro_rules! multi {
        ($t:ty) => {
            if let Ok(a) = npz.by_name::<ndarray::OwnedRepr<$t>, ndarray::Ix2>("y") {
                return Ok(Targets::Multi(a.mapv(|v| (v != (0 as $t)) as u8)));
            }
        };
    }
    multi!(u8);
    multi!(i64);
    multi!(i32);
    multi!(f32);
    multi!(f64);
    Err(DataError::format(path, "array `y`: expected [N] integers or floats, or [N, L] 0/1 indicators"))
}

fn read_int_vec(npz: &mut NpzReader<std::fs::File>, name: &str) -> std::result::Result<Vec<i64>, String> {
    macro_rules! try_int {
        ($t:ty) => {
            if let Ok(a) = npz.by_name::<ndarray::OwnedRepr<$t>, ndarray::Ix1>(name) {
                let a: Array1<$t> = a;
                return Ok(a.iter().map(|&v| v as i64).collect());
            }
        };
    }
    try_int!(i64);
    try_int!(i32);
    try_int!(u8);
    try_int!(i16);
    try_int!(u16);
    try_int!(u32);
    Err("expected a 1-D integer array".into())
}

/// A TOML error as one line, `FILE:LINE: message` (toml's own text spans several lines with a
/// caret picture).
fn toml_error(path: &Path, text: &str, e: &toml::de::Error) -> DataError {
    let msg = e.message().trim().replace('\n', "; ");
    match e.span() {
        Some(span) => DataError::parse(path, 1 + text.as_bytes()[..span.start.min(text.len())].iter().filter(|&&b| b == b'\n').count(), msg),
        None => DataError::format(path, msg),
    }
}
