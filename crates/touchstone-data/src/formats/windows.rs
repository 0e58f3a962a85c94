//! Cutting a run of time series into the terrain protocol's pieces and windows, shared by every
//! loader of timestamped recordings (`vulpi` CSV runs, `rosbag` bags), so that the same run gives
//! the same windows whatever file it came from.
//!
//! A run is one clock series (the signal's time steps) and other series at their own rates. Each
//! run is cut into `partition` s pieces (the group id, so no window of a piece is on both sides of
//! a split) and each piece into `window` s windows every `stride` s. The other series are
//! linearly resampled onto the clock (`rates=resampled`) or kept at their native rate as the
//! sample's streams (`rates=native`, which the fusion models read).

use super::csvutil::{resample_hold, resample_linear};
use crate::dataset::{Dataset, Modality, Sample, Signal, Stream, Target, TaskKind};
use crate::error::{DataError, Result};
use crate::spec::DataSpec;
use std::path::PathBuf;

/// The window options every timestamped loader takes.
pub(crate) const OPTIONS: [&str; 6] = ["partition", "window", "stride", "rates", "span", "resample"];

/// One time series of a run: times in seconds (increasing), row-major values.
pub(crate) struct Series {
    pub t: Vec<f32>,
    pub v: Vec<f32>,
    pub channels: usize,
    /// Where it came from, for messages (a file, or a bag file and topic).
    pub source: String,
    /// What one row is called in messages ("wheel rows", "messages").
    pub unit: &'static str,
}

/// `partition`, `window`, `stride` (seconds) and `rates` from a spec.
pub(crate) struct Windowing {
    pub partition_s: f32,
    pub window_s: f32,
    pub stride_s: f32,
    pub native: bool,
    /// `span=strict`: every other series must span the clock's whole run (within
    /// [`MAX_GAP_S`]); the default `span=common` cuts windows from the span they all cover.
    pub strict_span: bool,
    /// `resample=hold`: other series take their latest value before each clock row (what a
    /// live node knows at that instant) instead of the default `resample=linear` interpolation.
    pub hold: bool,
}

/// `resample=linear` (false, the default) or `resample=hold` (true).
pub fn hold_of(spec: &DataSpec) -> Result<bool> {
    match spec.option("resample").unwrap_or("linear") {
        "linear" => Ok(false),
        "hold" => Ok(true),
        other => Err(DataError::Spec { spec: spec.raw().into(), msg: format!("resample=`{other}`: expected linear or hold") }),
    }
}

impl Windowing {
    /// The options, defaulting to the published protocol (5 s pieces, 1.7 s windows every 0.1 s).
    pub fn from_spec(spec: &DataSpec) -> Result<Windowing> {
        let native = match spec.option("rates").unwrap_or("resampled") {
            "resampled" => false,
            "native" => true,
            other => return Err(DataError::Spec { spec: spec.raw().into(), msg: format!("rates=`{other}`: expected resampled or native") }),
        };
        let strict_span = match spec.option("span").unwrap_or("common") {
            "common" => false,
            "strict" => true,
            other => return Err(DataError::Spec { spec: spec.raw().into(), msg: format!("span=`{other}`: expected common or strict") }),
        };
        let partition_s: f32 = spec.option_parse("partition", 5.0)?;
        let window_s: f32 = spec.option_parse("window", 1.7)?;
        let stride_s: f32 = spec.option_parse("stride", 0.1)?;
        if !(window_s.is_finite() && stride_s.is_finite() && partition_s.is_finite() && window_s > 0.0 && stride_s > 0.0 && partition_s >= window_s) {
            return Err(DataError::Spec {
                spec: spec.raw().into(),
                msg: format!(
                    "partition={partition_s}, window={window_s}, stride={stride_s}: need finite values with window > 0, stride > 0 and partition >= window"
                ),
            });
        }
        Ok(Windowing { partition_s, window_s, stride_s, native, strict_span, hold: hold_of(spec)? })
    }
}

/// Most seconds another series may start after, or end before, the clock: beyond it the
/// resampled channels would be constant extrapolations, not measurements.
const MAX_GAP_S: f32 = 1.0;

/// Cuts one run into samples grouped as `{group_prefix}/part{K}`, each labelled with
/// `label(first time, last time)` of its rows (a window it gives no class is dropped).
pub(crate) fn cut_run(
    w: &Windowing,
    spec: &DataSpec,
    clock: &Series,
    others: &[Series],
    label: &dyn Fn(f32, f32) -> Option<usize>,
    group_prefix: &str,
    samples: &mut Vec<Sample>,
) -> Result<()> {
    let keep = covered_rows(w.strict_span, clock, others)?;
    let trimmed;
    let clock = if keep == (0..clock.t.len()) {
        clock
    } else {
        trimmed = clock.rows(keep);
        &trimmed
    };
    let n = clock.t.len();
    let run_signal = if w.native { Signal::new(clock.v.clone(), clock.channels) } else { merged(clock, others, w.hold) };
    let native: Vec<Signal> = others.iter().map(|o| Signal::new(o.v.clone(), o.channels)).collect();
    let dt = median_dt(&clock.t);
    let part = (w.partition_s / dt).round() as usize;
    let win = (w.window_s / dt).round() as usize;
    // A stride beyond the partition gives one window per partition, as the partition's length does.
    let stride = ((w.stride_s / dt).round() as usize).clamp(1, part.max(1));
    if win < 2 || dt.is_nan() || dt <= 0.0 {
        return Err(DataError::Spec {
            spec: spec.raw().into(),
            msg: format!(
                "window={} s is {win} steps of {}'s median interval ({dt} s): at least 2 are needed (is `time` in seconds?)",
                w.window_s, clock.source
            ),
        });
    }
    for (pi, p0) in (0..n).step_by(part).enumerate() {
        let p1 = (p0 + part).min(n);
        if p1 - p0 < win {
            continue;
        }
        let group = format!("{group_prefix}/part{pi}");
        let mut s = p0;
        while s + win <= p1 {
            // The class of the window's time span; none (unlabelled, or two labels) drops it.
            let Some(class) = label(clock.t[s], clock.t[s + win - 1]) else {
                s += stride;
                continue;
            };
            let streams = if w.native {
                // Each series' rows inside [first clock time, last clock time + dt).
                let (t0, t1) = (clock.t[s], clock.t[s + win - 1] + dt);
                others
                    .iter()
                    .zip(&native)
                    .map(|(o, sig)| {
                        let a = o.t.partition_point(|&t| t < t0);
                        let b = o.t.partition_point(|&t| t < t1);
                        if b <= a {
                            return Err(DataError::format(
                                PathBuf::from(&o.source),
                                format!("no {} between {t0:.2} s and {t1:.2} s (window of {})", o.unit, clock.source),
                            ));
                        }
                        Ok(sig.slice(a, b))
                    })
                    .collect::<Result<Vec<_>>>()?
            } else {
                Vec::new()
            };
            samples.push(Sample {
                signal: run_signal.slice(s, s + win),
                target: Target::Class(class),
                group: Some(group.clone()),
                partition: None,
                streams,
            });
            s += stride;
        }
    }
    Ok(())
}

/// The clock's rows with every other series linearly resampled onto its time steps, their
/// channels after the clock's.
pub(crate) fn merged(clock: &Series, others: &[Series], hold: bool) -> Signal {
    let n = clock.t.len();
    let resample = if hold { resample_hold } else { resample_linear };
    let resampled: Vec<Vec<f32>> = others.iter().map(|o| resample(&o.t, &o.v, o.channels, &clock.t)).collect();
    let width = clock.channels + others.iter().map(|o| o.channels).sum::<usize>();
    let mut rows = Vec::with_capacity(n * width);
    for t in 0..n {
        rows.extend_from_slice(&clock.v[t * clock.channels..(t + 1) * clock.channels]);
        for (o, r) in others.iter().zip(&resampled) {
            rows.extend_from_slice(&r[t * o.channels..(t + 1) * o.channels]);
        }
    }
    Signal::new(rows, width)
}

/// The clock's rows that every other series covers, as [`cut_run`] keeps them (with a note when
/// rows are dropped). Under `strict`, every other series must span the whole clock instead.
///
/// A series covers the times from one of its own median intervals before its first row to one
/// after its last: within that the resampled value is its nearest measurement, held (a 15 Hz
/// stream that ends 0.03 s before a 50 Hz clock still covers the clock's last rows). Beyond it
/// the values would be extrapolations, not measurements, so those clock rows are dropped. A
/// series covering less than half of the clock's run is an error: that is a wrong pairing of
/// files (or a dead sensor), not a ragged end.
pub(crate) fn covered_rows(strict: bool, clock: &Series, others: &[Series]) -> Result<std::ops::Range<usize>> {
    let n = clock.t.len();
    if strict {
        others.iter().try_for_each(|o| check_covers(o, clock))?;
        return Ok(0..n);
    }
    let (Some(&c0), Some(&c1)) = (clock.t.first(), clock.t.last()) else {
        return Err(DataError::format(PathBuf::from(&clock.source), format!("no {}", clock.unit)));
    };
    let (mut lo, mut hi) = (c0, c1);
    for o in others {
        let (Some(&o0), Some(&o1)) = (o.t.first(), o.t.last()) else {
            return Err(DataError::format(PathBuf::from(&o.source), format!("no {} (paired with {})", o.unit, clock.source)));
        };
        if o.t.len() < 2 {
            return Err(DataError::format(
                PathBuf::from(&o.source),
                format!("{} {} at {o0:.2} s: at least two are needed to resample onto {}", o.t.len(), o.unit, clock.source),
            ));
        }
        let dt = median_dt(&o.t);
        let (a, b) = (o0 - dt, o1 + dt);
        let overlap = (b.min(c1) - a.max(c0)).max(0.0);
        if overlap < 0.5 * (c1 - c0) {
            return Err(DataError::format(
                PathBuf::from(&o.source),
                format!(
                    "{} {} over {o0:.2}–{o1:.2} s do not span half of {}'s {c0:.2}–{c1:.2} s (they cover {:.0} % of it)",
                    o.t.len(),
                    o.unit,
                    clock.source,
                    100.0 * overlap / (c1 - c0).max(f32::MIN_POSITIVE)
                ),
            ));
        }
        lo = lo.max(a);
        hi = hi.min(b);
    }
    let first = clock.t.partition_point(|&t| t < lo);
    let end = clock.t.partition_point(|&t| t <= hi).max(first);
    if first > 0 || end < n {
        let head = if first > 0 { clock.t[first.min(n - 1)] - c0 } else { 0.0 };
        let tail = if end < n { c1 - clock.t[end.saturating_sub(1)] } else { 0.0 };
        crate::note!(
            "{}: {:.2} s dropped ({head:.2} s at the start, {tail:.2} s at the end: {} rows the other streams do not cover; span=strict refuses such a run)",
            clock.source,
            head + tail,
            n - (end - first),
        );
    }
    Ok(first..end)
}

/// A named series kind of a dataset: its modality name and channel names.
pub(crate) struct Part {
    pub name: String,
    pub channel_names: Vec<String>,
}

/// The dataset of cut runs: the clock's channels, then (resampled) the others' as further
/// modalities, or (native) the others as streams with their median rates (`other_dts[i]`: each
/// run's median interval of series `i`; `clock_dts`: the clock's, for the dataset's rate).
#[allow(clippy::too_many_arguments)]
pub(crate) fn assemble(
    name: &str,
    samples: Vec<Sample>,
    classes: Vec<String>,
    clock: Part,
    others: Vec<Part>,
    native: bool,
    clock_dts: &mut [f32],
    other_dts: &mut [Vec<f32>],
) -> Dataset {
    let mut channel_names = clock.channel_names.clone();
    let mut modalities = vec![Modality { name: clock.name, channels: (0..clock.channel_names.len()).collect() }];
    let mut streams = Vec::new();
    for (o, dts) in others.into_iter().zip(other_dts.iter_mut()) {
        if native {
            streams.push(Stream { name: o.name, channel_names: o.channel_names, rate_hz: rate_hz(dts), image: None });
        } else {
            let first = channel_names.len();
            channel_names.extend(o.channel_names);
            modalities.push(Modality { name: o.name, channels: (first..channel_names.len()).collect() });
        }
    }
    Dataset {
        name: name.into(),
        samples,
        channel_names,
        modalities,
        class_names: classes,
        task: TaskKind::Classification,
        streams,
        rate_hz: rate_hz(clock_dts),
    }
}

impl Series {
    /// The rows `range` of this series.
    pub(crate) fn rows(&self, range: std::ops::Range<usize>) -> Series {
        let c = self.channels;
        Series {
            t: self.t[range.clone()].to_vec(),
            v: self.v[range.start * c..range.end * c].to_vec(),
            channels: c,
            source: self.source.clone(),
            unit: self.unit,
        }
    }
}

pub(crate) fn median_dt(t: &[f32]) -> f32 {
    let mut d: Vec<f32> = t.windows(2).map(|w| w[1] - w[0]).collect();
    d.sort_by(|a, b| a.total_cmp(b));
    d.get(d.len() / 2).copied().unwrap_or(0.02)
}

/// Another series must span the clock's time (within [`MAX_GAP_S`]) with at least two rows.
fn check_covers(o: &Series, clock: &Series) -> Result<()> {
    let (Some(&p0), Some(&p1), Some(&i0), Some(&i1)) = (o.t.first(), o.t.last(), clock.t.first(), clock.t.last()) else {
        return Err(DataError::format(PathBuf::from(&o.source), format!("no {}", o.unit)));
    };
    if o.t.len() < 2 || p0 - i0 > MAX_GAP_S || i1 - p1 > MAX_GAP_S {
        return Err(DataError::format(
            PathBuf::from(&o.source),
            format!(
                "{} {} over {p0:.2}–{p1:.2} s do not span {}'s {i0:.2}–{i1:.2} s (at most {MAX_GAP_S} s may be missing at either end)",
                o.t.len(),
                o.unit,
                clock.source
            ),
        ));
    }
    Ok(())
}

/// A series' rate: the median over runs of each run's median interval, to 0.1 Hz.
fn rate_hz(dts: &mut [f32]) -> Option<f32> {
    dts.sort_by(f32::total_cmp);
    let dt = *dts.get(dts.len() / 2)?;
    (dt > 0.0).then(|| (10.0 / dt).round() / 10.0)
}
