//! The in-memory dataset every loader produces and every model consumes.

use crate::error::{DataError, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A `[time, channels]` signal, row-major (one row per time step).
/// Most classes a loader numbers itself when the file gives indices without names (a stray
/// 2^62 must not allocate names).
pub const MAX_UNNAMED_CLASSES: usize = 100_000;

/// A multichannel time series: time steps × channels, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Signal {
    /// `len() × channels` values, row-major (one row per time step).
    pub data: Vec<f32>,
    /// Channels per time step.
    pub channels: usize,
}

impl Signal {
    /// A signal from row-major `data` with `channels` values per time step.
    pub fn new(data: Vec<f32>, channels: usize) -> Self {
        debug_assert!(channels > 0 && data.len().is_multiple_of(channels));
        Signal { data, channels }
    }
    /// Time steps.
    pub fn len(&self) -> usize {
        self.data.len().checked_div(self.channels).unwrap_or(0)
    }
    /// No time steps.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
    /// Time step `t`'s channel values.
    pub fn row(&self, t: usize) -> &[f32] {
        &self.data[t * self.channels..(t + 1) * self.channels]
    }
    /// Channel `c` at time step `t`.
    pub fn at(&self, t: usize, c: usize) -> f32 {
        self.data[t * self.channels + c]
    }
    /// Keeps only the given channels, in the given order.
    pub fn select(&self, channels: &[usize]) -> Signal {
        let mut data = Vec::with_capacity(self.len() * channels.len());
        for t in 0..self.len() {
            let row = self.row(t);
            data.extend(channels.iter().map(|&c| row[c]));
        }
        Signal::new(data, channels.len())
    }
    /// Rows `start..end` as a new signal.
    pub fn slice(&self, start: usize, end: usize) -> Signal {
        Signal::new(self.data[start * self.channels..end * self.channels].to_vec(), self.channels)
    }
}

/// What a sample is labelled with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Target {
    /// Index into [`Dataset::class_names`].
    Class(usize),
    /// A set of indices into [`Dataset::class_names`].
    MultiLabel(Vec<usize>),
    /// A real value (regression), e.g. stiffness in N/m.
    Real(f32),
}

impl Target {
    /// The class index of a single-label target; `None` for the other kinds.
    pub fn class(&self) -> Option<usize> {
        match self {
            Target::Class(c) => Some(*c),
            _ => None,
        }
    }
}

/// What a dataset's targets are.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskKind {
    /// One class per sample (accuracy, Acc_min, macro F1).
    Classification,
    /// `multi_label` (also read as `multilabel`, the spelling the npz docs used).
    #[serde(alias = "multilabel")]
    MultiLabel,
    /// A real value per sample (MAE, MAPE, RMSE).
    Regression,
}

/// Which side of a dataset's own published split a sample belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Partition {
    /// The published training part.
    Train,
    /// The published test part.
    Test,
}

/// One recording: its signal, its target and where it may go in a split.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// The time series the models read (all channels on one clock).
    pub signal: Signal,
    /// What is to be learned from it.
    pub target: Target,
    /// Run, trial, partition or object: samples sharing a group never straddle a split.
    pub group: Option<String>,
    /// The dataset's own train/test split, when it has one.
    pub partition: Option<Partition>,
    /// Modalities recorded at their own clock (one per [`Dataset::streams`] entry), kept at
    /// their native rate and length instead of being resampled onto `signal`'s time steps.
    pub streams: Vec<Signal>,
}

impl Sample {
    /// The recording the sample was cut from: its group without the `/partK` suffix the window
    /// loaders give each partition of a run (`CONCRETE/run3/part4` → `CONCRETE/run3`), else the
    /// group itself (an object, a trial, a file); `None` without a group. Partitions of one run
    /// share its day, ground and speed, so a score calibrated on one against the others is lower
    /// than on a run never seen.
    pub fn recording(&self) -> Option<&str> {
        let group = self.group.as_deref()?;
        Some(match group.rsplit_once("/part") {
            Some((run, k)) if !run.is_empty() && !k.is_empty() && k.bytes().all(|b| b.is_ascii_digit()) => run,
            _ => group,
        })
    }
}

/// A named group of channels (e.g. `force` = Fx,Fy,Fz).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Modality {
    /// The modality's name (`force`, `imu`, …), as reports and `--modalities` spell it.
    pub name: String,
    /// Its channels: indices into [`Dataset::channel_names`].
    pub channels: Vec<usize>,
}

/// A modality with its own clock: every sample holds it in `Sample::streams`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stream {
    /// The stream's name, as reports spell it.
    pub name: String,
    /// Names of its channels, in order.
    pub channel_names: Vec<String>,
    /// Nominal sampling rate, when known (for reports only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_hz: Option<f32>,
    /// An image modality: each sample's stream is `height × width` pixels (row-major) of the
    /// stream's channels, every sample the same size.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub image: Option<ImageShape>,
}

/// Height × width of a dataset's images.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ImageShape {
    /// Pixel rows.
    pub height: usize,
    /// Pixel columns.
    pub width: usize,
}

/// A loaded dataset: samples, channel and class names, modalities and the task.
#[derive(Debug, Clone)]
pub struct Dataset {
    /// The dataset's name (for reports).
    pub name: String,
    /// Every sample, in the source's order.
    pub samples: Vec<Sample>,
    /// Names of the signal's channels, in order.
    pub channel_names: Vec<String>,
    /// Named groups of channels (force, torque, IMU, …).
    pub modalities: Vec<Modality>,
    /// Class names; a class target indexes this list (empty for regression).
    pub class_names: Vec<String>,
    /// Classification, multi-label or regression.
    pub task: TaskKind,
    /// Modalities at their own rates (empty for single-clock data): `modalities` group the
    /// channels of `signal`, these are the other series of each sample.
    pub streams: Vec<Stream>,
    /// The signals' sampling rate in Hz, where the format records time (timestamped runs and
    /// bags); `None` where it does not (a `.ts` case is just steps). Front-ends given in seconds
    /// turn into steps with it.
    pub rate_hz: Option<f32>,
}

impl Dataset {
    /// Channels of the signals.
    pub fn n_channels(&self) -> usize {
        self.channel_names.len()
    }
    /// Classes (or labels).
    pub fn n_classes(&self) -> usize {
        self.class_names.len()
    }
    /// Samples.
    pub fn len(&self) -> usize {
        self.samples.len()
    }
    /// No samples.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// The label sets of a multi-label dataset.
    pub fn label_sets(&self) -> Result<Vec<Vec<usize>>> {
        self.samples
            .iter()
            .enumerate()
            .map(|(i, s)| match &s.target {
                Target::MultiLabel(ls) => Ok(ls.clone()),
                other => Err(DataError::invalid(format!("{}: sample {i} has target {other:?}, expected a label set", self.name))),
            })
            .collect()
    }

    /// `[N * L]` 0/1 indicators of a multi-label dataset's label sets.
    pub fn multi_hot(&self) -> Result<Vec<f32>> {
        let l = self.n_classes();
        let mut out = vec![0f32; self.len() * l];
        for (i, set) in self.label_sets()?.iter().enumerate() {
            for &k in set {
                if k >= l {
                    return Err(DataError::invalid(format!("{}: sample {i} has label {k}, but only {l} labels", self.name)));
                }
                out[i * l + k] = 1.0;
            }
        }
        Ok(out)
    }

    /// The real targets of a regression set, or an error naming the first sample without one.
    pub fn real_targets(&self) -> Result<Vec<f64>> {
        self.samples
            .iter()
            .enumerate()
            .map(|(i, s)| match s.target {
                Target::Real(v) => Ok(v as f64),
                ref t => Err(DataError::invalid(format!("{}: sample {i} has target {t:?}, expected a real value", self.name))),
            })
            .collect()
    }

    /// Class index of every sample (classification only).
    pub fn labels(&self) -> Result<Vec<usize>> {
        self.samples
            .iter()
            .enumerate()
            .map(|(i, s)| {
                s.target
                    .class()
                    .ok_or_else(|| DataError::invalid(format!("{}: sample {i} has target {:?}, expected a class label", self.name, s.target)))
            })
            .collect()
    }

    /// The samples at `indices`, keeping every piece of metadata.
    pub fn subset(&self, indices: &[usize]) -> Dataset {
        Dataset { samples: indices.iter().map(|&i| self.samples[i].clone()).collect(), ..self.empty_like() }
    }

    /// The named modalities only (channel groups of `signal` in the dataset's channel order, and
    /// streams), for training on a subset of the sensors; the kept modalities are renumbered.
    pub fn with_modalities(&self, names: &[&str]) -> Result<Dataset> {
        let mut keep: Vec<usize> = Vec::new();
        let mut keep_streams: Vec<usize> = Vec::new();
        for &n in names {
            if let Some(i) = self.streams.iter().position(|s| s.name == n) {
                keep_streams.push(i);
                continue;
            }
            let m =
                self.modalities.iter().find(|m| m.name == n).ok_or_else(|| {
                    DataError::invalid(format!("{}: no modality `{n}` (declared: {})", self.name, self.modality_names().join(", ")))
                })?;
            keep.extend(&m.channels);
        }
        keep.sort_unstable();
        keep.dedup();
        keep_streams.sort_unstable();
        keep_streams.dedup();
        let new_index = |c: usize| keep.iter().position(|&k| k == c);
        let modalities = self
            .modalities
            .iter()
            .filter(|m| names.contains(&m.name.as_str()))
            .map(|m| Modality { name: m.name.clone(), channels: m.channels.iter().filter_map(|&c| new_index(c)).collect() })
            .collect();
        Ok(Dataset {
            name: format!("{} [{}]", self.name, names.join("+")),
            samples: self
                .samples
                .iter()
                .map(|s| Sample {
                    signal: s.signal.select(&keep),
                    streams: keep_streams.iter().map(|&i| s.streams[i].clone()).collect(),
                    ..s.clone()
                })
                .collect(),
            channel_names: keep.iter().map(|&c| self.channel_names[c].clone()).collect(),
            modalities,
            class_names: self.class_names.clone(),
            task: self.task,
            streams: keep_streams.iter().map(|&i| self.streams[i].clone()).collect(),
            rate_hz: self.rate_hz,
        })
    }

    /// Every modality's name: the channel groups of `signal`, then the streams.
    pub fn modality_names(&self) -> Vec<String> {
        self.modalities.iter().map(|m| m.name.clone()).chain(self.streams.iter().map(|s| s.name.clone())).collect()
    }

    /// Longest series of each stream over the samples.
    pub fn stream_max_lens(&self) -> Vec<usize> {
        (0..self.streams.len()).map(|i| self.samples.iter().map(|s| s.streams.get(i).map_or(0, |x| x.len())).max().unwrap_or(0)).collect()
    }

    /// Same metadata, no samples.
    pub fn empty_like(&self) -> Dataset {
        Dataset {
            name: self.name.clone(),
            samples: Vec::new(),
            channel_names: self.channel_names.clone(),
            modalities: self.modalities.clone(),
            class_names: self.class_names.clone(),
            task: self.task,
            streams: self.streams.clone(),
            rate_hz: self.rate_hz,
        }
    }

    /// Indices of the samples in a partition of the dataset's own split.
    pub fn partition_indices(&self, p: Partition) -> Vec<usize> {
        (0..self.len()).filter(|&i| self.samples[i].partition == Some(p)).collect()
    }

    /// Every sample carries the dataset's own train/test partition.
    pub fn has_own_split(&self) -> bool {
        !self.partition_indices(Partition::Test).is_empty() && !self.partition_indices(Partition::Train).is_empty()
    }

    /// Count of samples per class.
    pub fn class_counts(&self) -> Vec<usize> {
        let mut counts = vec![0; self.n_classes()];
        for s in &self.samples {
            match &s.target {
                Target::Class(c) => counts[*c] += 1,
                Target::MultiLabel(ls) => ls.iter().for_each(|&c| counts[c] += 1),
                Target::Real(_) => {}
            }
        }
        counts
    }

    /// Time steps of the shortest signal.
    pub fn min_len(&self) -> usize {
        self.samples.iter().map(|s| s.signal.len()).min().unwrap_or(0)
    }
    /// Time steps of the longest signal.
    pub fn max_len(&self) -> usize {
        self.samples.iter().map(|s| s.signal.len()).max().unwrap_or(0)
    }

    /// Checks the invariants every consumer relies on, so that a loader bug or a bad file is
    /// reported here, with the sample that breaks it, rather than as a panic in a model.
    pub fn validate(&self) -> Result<()> {
        let c = self.n_channels();
        if self.samples.is_empty() {
            return Err(DataError::invalid(format!("{}: the dataset has no samples", self.name)));
        }
        if c == 0 {
            return Err(DataError::invalid(format!("{}: the dataset has no channels", self.name)));
        }
        // Names that must be distinct: a repeated one would silently merge or shadow another.
        for (what, names) in [("channel", &self.channel_names), ("class", &self.class_names)] {
            if let Some(dup) = names.iter().enumerate().find(|(i, n)| names[..*i].contains(n)).map(|(_, n)| n) {
                return Err(DataError::invalid(format!("{}: {what} name `{dup}` appears twice: {what} names must be distinct", self.name)));
            }
        }
        let modality_names: Vec<&String> = self.modalities.iter().map(|m| &m.name).chain(self.streams.iter().map(|s| &s.name)).collect();
        // Names end up in reports, model.json and prediction lines: none empty (`modalities=:0-2`
        // named a modality ""), none with a NUL or another control character.
        for (what, names) in [
            ("modality", &modality_names.iter().map(|n| n.as_str()).collect::<Vec<_>>()),
            ("class", &self.class_names.iter().map(String::as_str).collect()),
            ("channel", &self.channel_names.iter().map(String::as_str).collect()),
        ] {
            if what == "modality" && names.iter().any(|n| n.is_empty()) {
                return Err(DataError::invalid(format!("{}: a {what} has an empty name: name every {what}", self.name)));
            }
            if let Some(n) = names.iter().find(|n| n.chars().any(char::is_control)) {
                return Err(DataError::invalid(format!(
                    "{}: {what} name `{}` holds a control character (NUL, tab, newline…): names must be printable",
                    self.name,
                    crate::io::excerpt(n, 60)
                )));
            }
        }
        if let Some(g) = self.samples.iter().filter_map(|s| s.group.as_deref()).find(|g| g.chars().any(char::is_control)) {
            return Err(DataError::invalid(format!(
                "{}: group `{}` holds a control character (NUL, tab, newline…): group names must be printable",
                self.name,
                crate::io::excerpt(g, 60)
            )));
        }
        if let Some(dup) = modality_names.iter().enumerate().find(|(i, n)| modality_names[..*i].contains(n)).map(|(_, n)| n) {
            return Err(DataError::invalid(format!("{}: modality `{dup}` is declared twice", self.name)));
        }
        self.validate_modalities_disjoint()?;
        for m in &self.modalities {
            if m.channels.is_empty() {
                return Err(DataError::invalid(format!("modality `{}` has no channels", m.name)));
            }
            if let Some(&bad) = m.channels.iter().find(|&&ch| ch >= c) {
                return Err(DataError::invalid(format!("modality `{}` names channel {bad}, but the data has {c} channels (0-{})", m.name, c - 1)));
            }
        }
        for (i, s) in self.samples.iter().enumerate() {
            let who = || match &s.group {
                Some(g) => format!("{}: sample {i} ({g})", self.name),
                None => format!("{}: sample {i}", self.name),
            };
            if s.signal.channels != c {
                return Err(DataError::invalid(format!("{}: has {} channels, expected {c}", who(), s.signal.channels)));
            }
            if s.signal.is_empty() {
                return Err(DataError::invalid(format!("{}: empty signal", who())));
            }
            if let Some(pos) = s.signal.data.iter().position(|v| !v.is_finite()) {
                return Err(DataError::invalid(format!(
                    "{}: non-finite value {} at time step {}, channel `{}`",
                    who(),
                    s.signal.data[pos],
                    pos / c,
                    self.channel_names[pos % c]
                )));
            }
            if s.streams.len() != self.streams.len() {
                return Err(DataError::invalid(format!("{}: has {} streams, expected {}", who(), s.streams.len(), self.streams.len())));
            }
            for (x, st) in s.streams.iter().zip(&self.streams) {
                let sc = st.channel_names.len();
                if let Some(img) = st.image.filter(|img| x.len() != img.height * img.width) {
                    return Err(DataError::invalid(format!(
                        "{}: image `{}` has {} pixels, expected {}×{}",
                        who(),
                        st.name,
                        x.len(),
                        img.height,
                        img.width
                    )));
                }
                if x.channels != sc || x.is_empty() {
                    return Err(DataError::invalid(format!(
                        "{}: stream `{}` has {} channels and {} steps, expected {sc} channels and at least one step",
                        who(),
                        st.name,
                        x.channels,
                        x.len()
                    )));
                }
                if let Some(pos) = x.data.iter().position(|v| !v.is_finite()) {
                    return Err(DataError::invalid(format!(
                        "{}: stream `{}`: non-finite value {} at step {}, channel `{}`",
                        who(),
                        st.name,
                        x.data[pos],
                        pos / sc,
                        st.channel_names[pos % sc]
                    )));
                }
            }
            match &s.target {
                Target::Class(k) if *k >= self.n_classes() => {
                    return Err(DataError::invalid(format!("{}: class index {k} but only {} classes", who(), self.n_classes())))
                }
                Target::Real(v) if !v.is_finite() => return Err(DataError::invalid(format!("{}: non-finite target {v}", who()))),
                _ => {}
            }
        }
        Ok(())
    }

    /// Requires a classification dataset with at least two non-empty classes.
    pub fn require_classification(&self) -> Result<()> {
        if self.task != TaskKind::Classification {
            return Err(DataError::invalid(format!("{}: this command needs class labels, but the dataset's target is {:?}", self.name, self.task)));
        }
        let counts = self.class_counts();
        let present = counts.iter().filter(|&&n| n > 0).count();
        if present < 2 {
            return Err(DataError::invalid(format!(
                "{}: only {present} class has samples ({}); classification needs at least two",
                self.name,
                self.class_names.iter().zip(&counts).filter(|(_, &n)| n > 0).map(|(c, n)| format!("{c}: {n}")).collect::<Vec<_>>().join(", ")
            )));
        }
        Ok(())
    }

    /// Overrides the modalities from a `name:first-last,...` declaration.
    pub fn set_modalities(&mut self, decl: &str) -> Result<()> {
        let mut mods = Vec::new();
        for part in decl.split(',').filter(|p| !p.is_empty()) {
            let (name, range) =
                part.split_once(':').ok_or_else(|| DataError::invalid(format!("modalities: `{part}` should be name:first-last (e.g. acc:0-2)")))?;
            let (a, b) = range.split_once('-').unwrap_or((range, range));
            let parse =
                |s: &str| s.trim().parse::<usize>().map_err(|_| DataError::invalid(format!("modalities: `{part}`: `{s}` is not a channel index")));
            let (a, b) = (parse(a)?, parse(b)?);
            if b < a {
                return Err(DataError::invalid(format!("modalities: `{part}`: range is reversed")));
            }
            // Checked before the range is built: a hostile `0-18446744073709551615` must not allocate.
            let c = self.n_channels();
            if b >= c {
                return Err(DataError::invalid(format!(
                    "modality `{name}` names channel {b}, but the data has {c} channels (0-{})",
                    c.saturating_sub(1)
                )));
            }
            mods.push(Modality { name: name.to_string(), channels: (a..=b).collect() });
        }
        self.modalities = mods;
        self.validate()
    }

    fn validate_modalities_disjoint(&self) -> Result<()> {
        let mut owner = BTreeMap::new();
        for m in &self.modalities {
            for &c in &m.channels {
                match owner.insert(c, &m.name) {
                    Some(prev) if prev == &m.name => return Err(DataError::invalid(format!("modality `{prev}` lists channel {c} twice"))),
                    Some(prev) => return Err(DataError::invalid(format!("modalities `{prev}` and `{}` both claim channel {c}", m.name))),
                    None => {}
                }
            }
        }
        Ok(())
    }

    /// Modalities in effect: the declared ones, or all channels as one modality.
    pub fn effective_modalities(&self) -> Vec<Modality> {
        if self.modalities.is_empty() {
            vec![Modality { name: "all".into(), channels: (0..self.n_channels()).collect() }]
        } else {
            self.modalities.clone()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_partition_belongs_to_its_run_and_other_groups_to_themselves() {
        let of = |group: Option<&str>| Sample {
            signal: Signal::new(vec![0.0; 2], 1),
            target: Target::Class(0),
            group: group.map(String::from),
            partition: None,
            streams: Vec::new(),
        };
        assert_eq!(of(Some("CONCRETE/run3/part4")).recording(), Some("CONCRETE/run3"));
        assert_eq!(of(Some("new/bags/day2.mcap/part12")).recording(), Some("new/bags/day2.mcap"));
        // Not a partition suffix: the group is the recording.
        for g in ["apple_3", "run/part", "run/partA", "/part2", "DIRT_ROAD/run1/partner"] {
            assert_eq!(of(Some(g)).recording(), Some(g), "{g}");
        }
        assert_eq!(of(None).recording(), None);
    }
}
