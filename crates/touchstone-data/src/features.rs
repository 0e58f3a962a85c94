//! Feature front-ends: a transform of each raw signal into the steps and channels a model reads,
//! fitted on nothing (so the same function runs in training, `predict` and `predict --stream`)
//! and stored with the model.
//!
//! The one front-end today is the short-time Fourier magnitude ([`Spectrogram`]): each chosen
//! channel is cut into frames of `window` steps every `hop` steps, tapered, transformed, and its
//! single-sided amplitude spectrum (`window / 2 + 1` bins) becomes that frame's features. Frames
//! are the new time steps; `channel × bin` the new channels (named `CHANNEL@BIN`). This is the
//! input of the spectrogram CNN of Vulpi et al. (2021) and of BorealTC (LaRocque et al. 2024),
//! whose `DFT` scales the same way (`|X| / N`, doubled except at DC and Nyquist).

use crate::dataset::{Dataset, Modality, Signal};
use crate::error::{DataError, Result};
use realfft::RealFftPlanner;
use serde::{Deserialize, Serialize};

/// A front-end, as written in `--features` and stored in `model.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Features {
    /// A short-time Fourier magnitude front-end.
    Spectrogram(Spectrogram),
}

/// The taper applied to each frame before the transform (symmetric, as numpy's `np.hamming`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Taper {
    /// No taper (a boxcar): Vulpi et al.'s original spectrogram.
    Rect,
    /// 0.54 − 0.46 cos(2πn / (N − 1)): BorealTC's "Hamming-windowed spectrogram".
    Hamming,
    /// 0.5 − 0.5 cos(2πn / (N − 1)).
    Hann,
}

/// How the spectral channels are grouped into modalities (what HAPTR2's Modality Attention
/// Layer weighs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Grouping {
    /// The data's own modalities, each holding the bins of its channels.
    Modality,
    /// One modality per frequency bin, across all channels ("bands as modalities").
    Band,
    /// One modality per input channel (its bins).
    Channel,
}

/// A short-time Fourier transform front-end: frames of `window` steps every `hop` steps, tapered, magnitudes per frequency bin.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Spectrogram {
    /// Frame length, in time steps (from [`Spectrogram::window_s`] at the data's rate when that
    /// is given).
    pub window: usize,
    /// Steps between frame starts.
    pub hop: usize,
    /// The frame asked for in seconds (`window=0.4s`, and the default): turned into `window`
    /// steps by the dataset's rate ([`Features::at_rate`]). `None`: asked for in steps.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window_s: Option<f32>,
    /// The hop asked for in seconds (`hop=0.2s`, and the default).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hop_s: Option<f32>,
    /// The data's rate (Hz) the seconds were turned into steps at; `None`: not known, or all in
    /// steps.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_hz: Option<f32>,
    /// The window each frame is multiplied by.
    pub taper: Taper,
    /// ln(amplitude + 1e-6) instead of the amplitude.
    pub log: bool,
    /// The input channels transformed, in order (`None`: all).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channels: Option<Vec<String>>,
    /// How the output bins are grouped into modalities.
    pub group: Grouping,
}

/// The options `spectrogram:` takes, for error messages.
const SPECTROGRAM_KEYS: &str =
    "window=STEPS|SECONDSs, hop=STEPS|SECONDSs, taper=rect|hamming|hann, log=true|false, channels=A;B;..., group=modality|band|channel";

/// The published frame and hop, in seconds.
const VULPI_WINDOW_S: f32 = 0.4;
const VULPI_HOP_S: f32 = 0.2;

impl Spectrogram {
    /// The published front-end: 0.4 s Hamming frames every 0.2 s, which are 20 and 10 steps at
    /// the terrain set's 50 Hz (the steps kept for data whose rate is unknown).
    pub fn vulpi() -> Spectrogram {
        Spectrogram {
            window: 20,
            hop: 10,
            window_s: Some(VULPI_WINDOW_S),
            hop_s: Some(VULPI_HOP_S),
            rate_hz: None,
            taper: Taper::Hamming,
            log: false,
            channels: None,
            group: Grouping::Modality,
        }
    }

    /// Frequency bins per channel.
    pub fn bins(&self) -> usize {
        self.window / 2 + 1
    }

    /// Frames of a signal of `steps` steps (0 when shorter than one frame).
    pub fn frames(&self, steps: usize) -> usize {
        if steps < self.window {
            0
        } else {
            (steps - self.window) / self.hop + 1
        }
    }

    /// The taper's `window` weights, as every frame is multiplied by them (also what an exported
    /// ONNX graph folds into its DFT kernels).
    pub fn taper_weights(&self) -> Vec<f32> {
        let n = self.window;
        if n == 1 {
            return vec![1.0];
        }
        (0..n)
            .map(|i| {
                let c = (2.0 * std::f64::consts::PI * i as f64 / (n - 1) as f64).cos();
                (match self.taper {
                    Taper::Rect => 1.0,
                    Taper::Hamming => 0.54 - 0.46 * c,
                    Taper::Hann => 0.5 - 0.5 * c,
                }) as f32
            })
            .collect()
    }
}

impl std::str::FromStr for Features {
    type Err = DataError;

    /// `spectrogram` or `spectrogram:window=20,hop=10,taper=hamming,log=false,channels=wx;wy,group=modality`
    /// (unnamed options keep [`Spectrogram::vulpi`]'s values).
    fn from_str(s: &str) -> Result<Features> {
        let (kind, opts) = s.split_once(':').unwrap_or((s, ""));
        if kind != "spectrogram" {
            return Err(DataError::invalid(format!("--features {s}: unknown front-end `{kind}`, expected `spectrogram[:{SPECTROGRAM_KEYS}]`")));
        }
        let mut sp = Spectrogram::vulpi();
        for kv in opts.split(',').filter(|kv| !kv.is_empty()) {
            let (k, v) =
                kv.split_once('=').ok_or_else(|| DataError::invalid(format!("--features {s}: `{kv}` is not KEY=VALUE ({SPECTROGRAM_KEYS})")))?;
            let bad = |what: &str| DataError::invalid(format!("--features {s}: {k}={v}: expected {what}"));
            match k {
                "window" => match seconds(v) {
                    Some(t) => sp.window_s = Some(t.ok_or_else(|| bad("a positive number of seconds"))?),
                    None => {
                        sp.window = v.parse().ok().filter(|&w| (2..=4096).contains(&w)).ok_or_else(|| bad("a frame of 2 to 4096 steps"))?;
                        sp.window_s = None;
                    }
                },
                "hop" => match seconds(v) {
                    Some(t) => sp.hop_s = Some(t.ok_or_else(|| bad("a positive number of seconds"))?),
                    None => {
                        sp.hop = v.parse().ok().filter(|&h| h >= 1).ok_or_else(|| bad("at least 1 step"))?;
                        sp.hop_s = None;
                    }
                },
                "taper" => {
                    sp.taper = match v {
                        "rect" | "boxcar" => Taper::Rect,
                        "hamming" => Taper::Hamming,
                        "hann" => Taper::Hann,
                        _ => return Err(bad("rect, hamming or hann")),
                    }
                }
                "log" => sp.log = v.parse().map_err(|_| bad("true or false"))?,
                "channels" => {
                    let names: Vec<String> = v.split(';').map(str::trim).filter(|n| !n.is_empty()).map(String::from).collect();
                    if names.is_empty() {
                        return Err(bad("channel names separated by `;`"));
                    }
                    sp.channels = Some(names);
                }
                "group" => {
                    sp.group = match v {
                        "modality" => Grouping::Modality,
                        "band" => Grouping::Band,
                        "channel" => Grouping::Channel,
                        _ => return Err(bad("modality, band or channel")),
                    }
                }
                _ => return Err(DataError::invalid(format!("--features {s}: unknown option `{k}` ({SPECTROGRAM_KEYS})"))),
            }
        }
        Ok(Features::Spectrogram(sp))
    }
}

/// `Some` for a value in seconds (`0.4s`): the seconds if positive and finite.
fn seconds(v: &str) -> Option<Option<f32>> {
    let t = v.strip_suffix('s')?;
    Some(t.parse::<f32>().ok().filter(|t| t.is_finite() && *t > 0.0))
}

/// What a front-end makes of a dataset's channels: which input channels it reads, the output
/// channels' names and the modalities over them.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// The input channels read, in order (indices into the dataset's channels).
    pub inputs: Vec<usize>,
    /// The output channels' names.
    pub channel_names: Vec<String>,
    /// The modalities over the output channels.
    pub modalities: Vec<Modality>,
}

impl Features {
    /// The front-end for data sampled at `rate_hz`: a frame or hop given in seconds becomes that
    /// many steps (at least 2 for the frame, 1 for the hop). Without a rate, the published
    /// defaults keep their 50 Hz steps (with a note); seconds asked for explicitly are an error.
    pub fn at_rate(&self, rate_hz: Option<f32>) -> Result<Features> {
        let Features::Spectrogram(sp) = self;
        let mut sp = sp.clone();
        if sp.window_s.is_none() && sp.hop_s.is_none() {
            return Ok(Features::Spectrogram(sp));
        }
        let Some(rate) = rate_hz.filter(|r| r.is_finite() && *r > 0.0) else {
            let default = |v: Option<f32>, d: f32| v.is_none_or(|v| v == d);
            if default(sp.window_s, VULPI_WINDOW_S) && default(sp.hop_s, VULPI_HOP_S) {
                crate::note!(
                    "note: the data's sampling rate is unknown: the spectrogram's 0.4 s / 0.2 s defaults are taken as {} / {} steps (50 Hz); give window= and hop= in steps to choose",
                    sp.window,
                    sp.hop
                );
                return Ok(Features::Spectrogram(sp));
            }
            return Err(DataError::invalid(
                "--features spectrogram: a window or hop in seconds needs the data's sampling rate, which this format does not record: give them in steps",
            ));
        };
        if let Some(w) = sp.window_s {
            sp.window = ((w * rate).round() as usize).clamp(2, 4096);
        }
        if let Some(h) = sp.hop_s {
            sp.hop = ((h * rate).round() as usize).max(1);
        }
        sp.rate_hz = Some(rate);
        Ok(Features::Spectrogram(sp))
    }

    /// One line for reports: `spectrogram, 40-step frames every 20 steps (0.4 s / 0.2 s at 100 Hz), hamming`.
    pub fn describe(&self) -> String {
        let sp = self.spectrogram();
        let secs = match sp.rate_hz {
            Some(r) => format!(" ({} s / {} s at {r} Hz)", sp.window as f32 / r, sp.hop as f32 / r),
            None => String::new(),
        };
        let taper = match sp.taper {
            Taper::Rect => "rect",
            Taper::Hamming => "hamming",
            Taper::Hann => "hann",
        };
        format!("spectrogram, {}-step frames every {} steps{secs}, {taper}{}", sp.window, sp.hop, if sp.log { ", log" } else { "" })
    }

    /// The spectrogram's parameters (the only front-end).
    pub fn spectrogram(&self) -> &Spectrogram {
        match self {
            Features::Spectrogram(s) => s,
        }
    }

    /// Output steps of an input of `steps` steps.
    pub fn out_steps(&self, steps: usize) -> usize {
        self.spectrogram().frames(steps)
    }

    /// The layout over input channels `names` grouped by `modalities` (empty: one group).
    pub fn layout(&self, names: &[String], modalities: &[Modality]) -> Result<Layout> {
        let sp = self.spectrogram();
        let inputs: Vec<usize> = match &sp.channels {
            None => (0..names.len()).collect(),
            Some(chosen) => chosen
                .iter()
                .map(|n| {
                    names.iter().position(|c| c == n).ok_or_else(|| {
                        DataError::invalid(format!(
                            "--features spectrogram: channels: `{n}` is not a channel of the data (has: {})",
                            names.join(", ")
                        ))
                    })
                })
                .collect::<Result<_>>()?,
        };
        let bins = sp.bins();
        let channel_names = inputs.iter().flat_map(|&c| (0..bins).map(move |b| format!("{}@{b}", names[c]))).collect();
        // Output channel of (input position p, bin b) is p * bins + b.
        let of_inputs = |chs: &[usize]| -> Vec<usize> {
            inputs.iter().enumerate().filter(|(_, c)| chs.contains(c)).flat_map(|(p, _)| p * bins..(p + 1) * bins).collect()
        };
        let modalities = match sp.group {
            Grouping::Modality => modalities
                .iter()
                .map(|m| Modality { name: m.name.clone(), channels: of_inputs(&m.channels) })
                .filter(|m| !m.channels.is_empty())
                .collect(),
            Grouping::Band => {
                (0..bins).map(|b| Modality { name: format!("bin{b}"), channels: (0..inputs.len()).map(|p| p * bins + b).collect() }).collect()
            }
            Grouping::Channel => {
                inputs.iter().enumerate().map(|(p, &c)| Modality { name: names[c].clone(), channels: (p * bins..(p + 1) * bins).collect() }).collect()
            }
        };
        Ok(Layout { inputs, channel_names, modalities })
    }

    /// The front-end applied to one raw signal whose channels are the layout's input set.
    /// `context` names the sample in the error of a signal shorter than one frame. (Many
    /// signals: plan it once with [`FrontEnd::new`].)
    pub fn apply(&self, signal: &Signal, layout: &Layout, context: &str) -> Result<Signal> {
        FrontEnd::new(self, layout.clone()).apply(signal, context)
    }

    /// The front-end applied to every sample of `ds`: the returned dataset has the layout's
    /// channels and modalities. Data with modalities at their own rates is refused (each would
    /// need its own frames).
    pub fn apply_dataset(&self, ds: &Dataset) -> Result<Dataset> {
        if let Some(s) = ds.streams.first() {
            return Err(DataError::invalid(format!(
                "--features spectrogram: the data's `{}` modality has its own rate; load it resampled onto one clock (drop `rates=native`)",
                s.name
            )));
        }
        let front_end = FrontEnd::new(self, self.layout(&ds.channel_names, &ds.effective_modalities())?);
        let mut out = ds.clone();
        for (i, s) in out.samples.iter_mut().enumerate() {
            s.signal = front_end.apply(&s.signal, &format!("{}: sample {i}", ds.name))?;
        }
        out.channel_names = front_end.layout.channel_names;
        out.modalities = front_end.layout.modalities;
        Ok(out)
    }
}

/// A front-end planned for one layout: the transform and the taper are made once, so applying
/// it to many windows (a dataset, `predict`, `predict --stream`) does not plan them again.
#[derive(Clone)]
pub struct FrontEnd {
    spectrogram: Spectrogram,
    layout: Layout,
    taper: Vec<f32>,
    fft: std::sync::Arc<dyn realfft::RealToComplex<f32>>,
}

impl std::fmt::Debug for FrontEnd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FrontEnd").field("spectrogram", &self.spectrogram).field("layout", &self.layout).finish()
    }
}

impl FrontEnd {
    /// A front-end computing `features` with the channel `layout` resolved for a dataset.
    pub fn new(features: &Features, layout: Layout) -> FrontEnd {
        let sp = features.spectrogram().clone();
        let fft = RealFftPlanner::<f32>::new().plan_fft_forward(sp.window);
        FrontEnd { taper: sp.taper_weights(), spectrogram: sp, layout, fft }
    }

    /// The input and output channels.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// The front-end applied to one raw signal whose channels are the layout's input set.
    /// `context` names the sample in the error of a signal shorter than one frame.
    pub fn apply(&self, signal: &Signal, context: &str) -> Result<Signal> {
        let (sp, layout, fft) = (&self.spectrogram, &self.layout, &self.fft);
        let frames = sp.frames(signal.len());
        if frames == 0 {
            return Err(DataError::invalid(format!(
                "{context}: {} time steps, the spectrogram front-end needs at least one frame of {} steps",
                signal.len(),
                sp.window
            )));
        }
        let (n, bins) = (sp.window, sp.bins());
        let (mut frame, mut spectrum, mut scratch) = (fft.make_input_vec(), fft.make_output_vec(), fft.make_scratch_vec());
        let width = layout.inputs.len() * bins;
        let mut out = vec![0f32; frames * width];
        for f in 0..frames {
            let start = f * sp.hop;
            for (p, &c) in layout.inputs.iter().enumerate() {
                for (i, v) in frame.iter_mut().enumerate() {
                    *v = signal.at(start + i, c) * self.taper[i];
                }
                fft.process_with_scratch(&mut frame, &mut spectrum, &mut scratch)
                    .map_err(|e| DataError::invalid(format!("{context}: spectrogram transform failed: {e}")))?;
                let dst = &mut out[f * width + p * bins..f * width + (p + 1) * bins];
                for (b, (d, z)) in dst.iter_mut().zip(&spectrum).enumerate() {
                    // Single-sided amplitude: every bin but DC (and Nyquist, for even N) carries
                    // the energy of its mirror image too.
                    let double = b != 0 && !(n % 2 == 0 && b == n / 2);
                    let a = z.norm() / n as f32 * if double { 2.0 } else { 1.0 };
                    *d = if sp.log { (a + 1e-6).ln() } else { a };
                }
            }
        }
        Ok(Signal::new(out, width))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(s: &str) -> Features {
        s.parse().unwrap()
    }

    /// A plain DFT, the definition the FFT must agree with.
    fn dft_amplitude(x: &[f32], b: usize) -> f32 {
        let n = x.len();
        let (mut re, mut im) = (0f64, 0f64);
        for (t, &v) in x.iter().enumerate() {
            let a = -2.0 * std::f64::consts::PI * (b * t) as f64 / n as f64;
            re += v as f64 * a.cos();
            im += v as f64 * a.sin();
        }
        ((re * re + im * im).sqrt() / n as f64) as f32
    }

    #[test]
    fn a_sinusoid_lands_in_its_bin_with_its_amplitude() {
        // 50 Hz sampling, 20-step frames: bins every 2.5 Hz; a 5 Hz sine of amplitude 3 on an
        // offset of 1.5 → DC 1.5 and bin 2 of amplitude 3 (rect taper: exact).
        let f = spec("spectrogram:taper=rect");
        let x: Vec<f32> = (0..85).map(|t| 1.5 + 3.0 * (2.0 * std::f32::consts::PI * 5.0 * t as f32 / 50.0).sin()).collect();
        let sig = Signal::new(x, 1);
        let layout = f.layout(&["a".into()], &[]).unwrap();
        let y = f.apply(&sig, &layout, "s").unwrap();
        assert_eq!((y.len(), y.channels), (7, 11), "(85 − 20) / 10 + 1 frames of 11 bins");
        for fr in 0..7 {
            let row = y.row(fr);
            assert!((row[0] - 1.5).abs() < 1e-4, "DC {}", row[0]);
            assert!((row[2] - 3.0).abs() < 1e-4, "bin 2 {}", row[2]);
            for (b, &v) in row.iter().enumerate().filter(|(b, _)| ![0, 2].contains(b)) {
                assert!(v.abs() < 1e-4, "bin {b}: {v}");
            }
        }
    }

    #[test]
    fn hamming_frames_equal_the_tapered_definition() {
        let f = spec("spectrogram:window=16,hop=5,taper=hamming");
        let x: Vec<f32> = (0..60).map(|t| ((t * 37 % 11) as f32 - 5.0) / 3.0).collect();
        let sig = Signal::new(x.clone(), 1);
        let layout = f.layout(&["a".into()], &[]).unwrap();
        let y = f.apply(&sig, &layout, "s").unwrap();
        assert_eq!(y.len(), 9);
        for fr in 0..9 {
            let w: Vec<f32> = (0..16).map(|i| x[fr * 5 + i] * (0.54 - 0.46 * (2.0 * std::f64::consts::PI * i as f64 / 15.0).cos()) as f32).collect();
            for b in 0..9 {
                let expect = dft_amplitude(&w, b) * if b == 0 || b == 8 { 1.0 } else { 2.0 };
                assert!((y.at(fr, b) - expect).abs() < 1e-4, "frame {fr} bin {b}: {} vs {expect}", y.at(fr, b));
            }
        }
    }

    #[test]
    fn layouts_name_channels_and_group_modalities() {
        let names: Vec<String> = ["wx", "wy", "vel"].iter().map(|s| s.to_string()).collect();
        let mods = vec![Modality { name: "imu".into(), channels: vec![0, 1] }, Modality { name: "wheel".into(), channels: vec![2] }];
        let l = spec("spectrogram:window=4").layout(&names, &mods).unwrap();
        assert_eq!(l.channel_names[..4], ["wx@0", "wx@1", "wx@2", "wy@0"]);
        assert_eq!(l.modalities[0].channels, (0..6).collect::<Vec<_>>());
        assert_eq!(l.modalities[1].channels, vec![6, 7, 8]);
        let l = spec("spectrogram:window=4,channels=vel;wx,group=band").layout(&names, &mods).unwrap();
        assert_eq!(l.inputs, vec![2, 0]);
        assert_eq!(l.modalities.len(), 3);
        assert_eq!(l.modalities[1].channels, vec![1, 4], "bin 1 of vel, then of wx");
        let l = spec("spectrogram:window=4,group=channel").layout(&names, &mods).unwrap();
        assert_eq!(l.modalities[2], Modality { name: "vel".into(), channels: vec![6, 7, 8] });
        let e = spec("spectrogram:channels=zz").layout(&names, &mods).unwrap_err().to_string();
        assert!(e.contains("`zz`") && e.contains("wx, wy, vel"), "{e}");
    }

    #[test]
    fn bad_options_and_short_signals_are_named() {
        for (s, want) in [
            ("cepstrum", "unknown front-end `cepstrum`"),
            ("spectrogram:window=1", "window=1"),
            ("spectrogram:hop=0", "hop=0"),
            ("spectrogram:taper=kaiser", "rect, hamming or hann"),
            ("spectrogram:size=3", "unknown option `size`"),
            ("spectrogram:log", "not KEY=VALUE"),
        ] {
            let e = s.parse::<Features>().unwrap_err().to_string();
            assert!(e.contains(want), "{s}: {e}");
        }
        let f = spec("spectrogram");
        let layout = f.layout(&["a".into()], &[]).unwrap();
        let e = f.apply(&Signal::new(vec![0.0; 19], 1), &layout, "run3: sample 7").unwrap_err().to_string();
        assert!(e.contains("run3: sample 7") && e.contains("19 time steps") && e.contains("20 steps"), "{e}");
        // Log scale: ln(a + 1e-6) of the same amplitudes.
        let x = Signal::new((0..40).map(|t| (t as f32 * 0.3).sin()).collect(), 1);
        let lin = f.apply(&x, &layout, "s").unwrap();
        let log = spec("spectrogram:log=true").apply(&x, &layout, "s").unwrap();
        for (a, l) in lin.data.iter().zip(&log.data) {
            assert!(((a + 1e-6).ln() - l).abs() < 1e-5);
        }
    }
}
