//! A window's spectral signature: a fixed-length summary that does not depend on where in the
//! window an event falls, for telling "like the windows a model was trained on" from "never
//! seen" (issue 35's novelty score measures distances between signatures).
//!
//! Per channel, at each of the [`SEGMENTS`] resolutions: the log of the Welch power spectrum
//! (Hann segments, half overlapping, each with its own mean removed, powers averaged over the
//! segments); then the channel's mean and the log of its standard deviation. A window shorter
//! than a segment is one zero-padded segment. Three resolutions because short segments resolve
//! bursts and long ones tones: on the wheeled-robot set, leave one terrain out, the novelty score
//! on 8 + 16 + 32-step segments told unseen terrain apart with AUROC 0.886 ± 0.016 over five
//! seeds, on 16 + 32 0.883, on 32 alone 0.873 (docs/results/novelty-scores). Every entry is an
//! affine function of the channel's scale and offset, so after each entry is standardised over a reference set,
//! signatures of raw and of standardised windows agree (up to rounding).

use crate::Signal;
use realfft::RealFftPlanner;

/// Steps per Welch segment at each resolution (half-overlapping).
pub const SEGMENTS: [usize; 3] = [8, 16, 32];
/// Frequency bins per channel, over all resolutions (`segment / 2 + 1` each).
pub const BINS: usize = SEGMENTS[0] / 2 + SEGMENTS[1] / 2 + SEGMENTS[2] / 2 + 3;
/// Entries per channel: the bins, the mean and the log standard deviation.
pub const PER_CHANNEL: usize = BINS + 2;

/// Keeps the log of a silent channel's power finite.
const FLOOR: f64 = 1e-12;

/// One resolution: its transform and its taper.
#[derive(Clone)]
struct Resolution {
    fft: std::sync::Arc<dyn realfft::RealToComplex<f32>>,
    hann: Vec<f32>,
}

/// The transforms and tapers, planned once for many windows.
#[derive(Clone)]
pub struct SignaturePlan {
    resolutions: Vec<Resolution>,
}

impl std::fmt::Debug for SignaturePlan {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SignaturePlan").field("segments", &SEGMENTS).finish()
    }
}

impl Default for SignaturePlan {
    fn default() -> Self {
        Self::new()
    }
}

impl SignaturePlan {
    /// Plans the segment transforms.
    pub fn new() -> SignaturePlan {
        let mut planner = RealFftPlanner::<f32>::new();
        let resolutions = SEGMENTS
            .iter()
            .map(|&segment| Resolution {
                fft: planner.plan_fft_forward(segment),
                // The symmetric Hann window (zero at both ends), as numpy's `hanning`.
                hann: (0..segment).map(|n| (0.5 - 0.5 * (std::f64::consts::TAU * n as f64 / (segment - 1) as f64).cos()) as f32).collect(),
            })
            .collect();
        SignaturePlan { resolutions }
    }

    /// Entries in the signature of a window of `channels` channels.
    pub fn len(channels: usize) -> usize {
        channels * PER_CHANNEL
    }

    /// The signature of one window: [`PER_CHANNEL`] entries per channel, channel after channel
    /// (each channel's bins from the shortest segments to the longest, then its mean and log
    /// standard deviation).
    pub fn signature(&self, signal: &Signal) -> Vec<f32> {
        let channels = signal.channels;
        let mut out = Vec::with_capacity(Self::len(channels));
        // Each channel's mean and spread over the window (a constant channel's spread is 1).
        let moments = crate::transform::Standardizer::fit_signals(std::iter::once(signal), channels);
        for c in 0..channels {
            for r in &self.resolutions {
                r.log_power(signal, c, &mut out);
            }
            out.push(moments.mean[c]);
            out.push(moments.std[c].ln());
        }
        out
    }
}

impl Resolution {
    /// Appends channel `c`'s Welch log-power spectrum at this resolution to `out`.
    fn log_power(&self, signal: &Signal, c: usize, out: &mut Vec<f32>) {
        let (t, segment) = (signal.len(), self.hann.len());
        let (mut frame, mut spectrum, mut scratch) = (self.fft.make_input_vec(), self.fft.make_output_vec(), self.fft.make_scratch_vec());
        let starts: Vec<usize> = if t < segment { vec![0] } else { (0..=t - segment).step_by(segment / 2).collect() };
        let mut power = vec![0f64; spectrum.len()];
        for &start in &starts {
            let n = segment.min(t - start);
            let mean = (0..n).map(|i| signal.at(start + i, c) as f64).sum::<f64>() / n as f64;
            for (i, v) in frame.iter_mut().enumerate() {
                *v = if i < n { (signal.at(start + i, c) as f64 - mean) as f32 * self.hann[i] } else { 0.0 };
            }
            // A segment of `segment` finite values: the transform cannot fail on its lengths.
            self.fft.process_with_scratch(&mut frame, &mut spectrum, &mut scratch).expect("planned segment lengths");
            for (p, z) in power.iter_mut().zip(&spectrum) {
                *p += z.norm_sqr() as f64;
            }
        }
        out.extend(power.iter().map(|&p| (p / starts.len() as f64 + FLOOR).ln() as f32));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sine(t: usize, period: f64, amplitude: f64, offset: f64) -> Signal {
        Signal::new((0..t).map(|i| (offset + amplitude * (std::f64::consts::TAU * i as f64 / period).sin()) as f32).collect(), 1)
    }

    /// Where each resolution's bins start in a channel's entries.
    fn offsets() -> [usize; 3] {
        [0, SEGMENTS[0] / 2 + 1, SEGMENTS[0] / 2 + SEGMENTS[1] / 2 + 2]
    }

    #[test]
    fn a_sine_peaks_in_its_bin_and_scale_and_offset_move_every_entry_by_a_constant() {
        let plan = SignaturePlan::new();
        let a = plan.signature(&sine(96, 8.0, 1.0, 0.0));
        assert_eq!(a.len(), PER_CHANNEL);
        // Period 8 steps: bin segment / 8 at every resolution (1, 2, 4).
        for (&segment, at) in SEGMENTS.iter().zip(offsets()) {
            let bins = &a[at..at + segment / 2 + 1];
            let peak = (0..bins.len()).max_by(|&i, &j| bins[i].total_cmp(&bins[j])).unwrap();
            assert_eq!(peak, segment / 8, "segment {segment}: {bins:?}");
        }
        // Mean 0 and std 1/√2.
        assert!(a[BINS].abs() < 1e-6 && (a[BINS + 1] - (0.5f32).sqrt().ln()).abs() < 1e-4, "{:?}", &a[BINS..]);
        // Three times the amplitude: every log power up by ln 9, the log std by ln 3; an offset
        // moves only the mean (each segment's own mean is removed).
        let b = plan.signature(&sine(96, 8.0, 3.0, 5.0));
        for i in 0..BINS {
            if a[i] > -20.0 {
                assert!((b[i] - a[i] - 9f32.ln()).abs() < 1e-3, "bin {i}: {} vs {}", b[i], a[i]);
            }
        }
        assert!((b[BINS] - 5.0).abs() < 1e-5 && (b[BINS + 1] - a[BINS + 1] - 3f32.ln()).abs() < 1e-4);
    }

    #[test]
    fn windows_shorter_than_a_segment_and_silent_channels_stay_finite() {
        let plan = SignaturePlan::new();
        let s = Signal::new(vec![1.0; 20 * 2], 2);
        let sig = plan.signature(&s);
        assert_eq!(sig.len(), 2 * PER_CHANNEL);
        assert!(sig.iter().all(|v| v.is_finite()));
        // A shifted window of the same stationary signal has (nearly) the same spectrum.
        let (x, y) = (plan.signature(&sine(160, 10.0, 1.0, 0.0)), plan.signature(&Signal::new(sine(170, 10.0, 1.0, 0.0).data[7..167].to_vec(), 1)));
        let longest = offsets()[2]..BINS;
        let peak = longest.clone().max_by(|&i, &j| x[i].total_cmp(&x[j])).unwrap();
        assert!((x[peak] - y[peak]).abs() < 0.05, "{} vs {}", x[peak], y[peak]);
    }
}
