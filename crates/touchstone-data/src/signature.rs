//! A window's spectral signature: a fixed-length summary that does not depend on where in the
//! window an event falls, for telling "like the windows a model was trained on" from "never
//! seen" (issue 35's novelty score measures distances between signatures).
//!
//! Per channel: the log of the Welch power spectrum (Hann segments of [`SEGMENT`] steps, half
//! overlapping, each with its own mean removed, powers averaged over the segments), then the
//! channel's mean and the log of its standard deviation. A window shorter than one segment is one
//! zero-padded segment. Every entry is an affine function of the channel's scale and offset, so
//! after each entry is standardised over a reference set, signatures of raw and of standardised
//! windows agree (up to rounding).

use crate::Signal;
use realfft::RealFftPlanner;

/// Steps per Welch segment (half-overlapping): 17 frequency bins.
pub const SEGMENT: usize = 32;
/// Frequency bins per channel.
pub const BINS: usize = SEGMENT / 2 + 1;
/// Entries per channel: the bins, the mean and the log standard deviation.
pub const PER_CHANNEL: usize = BINS + 2;

/// Keeps the log of a silent channel's power finite.
const FLOOR: f64 = 1e-12;

/// The transform and the taper, planned once for many windows.
#[derive(Clone)]
pub struct SignaturePlan {
    fft: std::sync::Arc<dyn realfft::RealToComplex<f32>>,
    hann: Vec<f32>,
}

impl std::fmt::Debug for SignaturePlan {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SignaturePlan").field("segment", &SEGMENT).finish()
    }
}

impl Default for SignaturePlan {
    fn default() -> Self {
        Self::new()
    }
}

impl SignaturePlan {
    /// Plans the segment transform.
    pub fn new() -> SignaturePlan {
        let fft = RealFftPlanner::<f32>::new().plan_fft_forward(SEGMENT);
        // The symmetric Hann window (zero at both ends), as numpy's `hanning`.
        let hann = (0..SEGMENT).map(|n| (0.5 - 0.5 * (std::f64::consts::TAU * n as f64 / (SEGMENT - 1) as f64).cos()) as f32).collect();
        SignaturePlan { fft, hann }
    }

    /// Entries in the signature of a window of `channels` channels.
    pub fn len(channels: usize) -> usize {
        channels * PER_CHANNEL
    }

    /// The signature of one window: [`PER_CHANNEL`] entries per channel, channel after channel.
    pub fn signature(&self, signal: &Signal) -> Vec<f32> {
        let (t, channels) = (signal.len(), signal.channels);
        let (mut frame, mut spectrum, mut scratch) = (self.fft.make_input_vec(), self.fft.make_output_vec(), self.fft.make_scratch_vec());
        let starts: Vec<usize> = if t < SEGMENT { vec![0] } else { (0..=t - SEGMENT).step_by(SEGMENT / 2).collect() };
        let mut out = Vec::with_capacity(Self::len(channels));
        let mut power = [0f64; BINS];
        // Each channel's mean and spread over the window (a constant channel's spread is 1).
        let moments = crate::transform::Standardizer::fit_signals(std::iter::once(signal), channels);
        for c in 0..channels {
            power.fill(0.0);
            for &start in &starts {
                let n = SEGMENT.min(t - start);
                let mean = (0..n).map(|i| signal.at(start + i, c) as f64).sum::<f64>() / n as f64;
                for (i, v) in frame.iter_mut().enumerate() {
                    *v = if i < n { (signal.at(start + i, c) as f64 - mean) as f32 * self.hann[i] } else { 0.0 };
                }
                // A segment of SEGMENT finite values: the transform cannot fail on its lengths.
                self.fft.process_with_scratch(&mut frame, &mut spectrum, &mut scratch).expect("planned segment lengths");
                for (p, z) in power.iter_mut().zip(&spectrum) {
                    *p += z.norm_sqr() as f64;
                }
            }
            out.extend(power.iter().map(|&p| (p / starts.len() as f64 + FLOOR).ln() as f32));
            out.push(moments.mean[c]);
            out.push(moments.std[c].ln());
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sine(t: usize, period: f64, amplitude: f64, offset: f64) -> Signal {
        Signal::new((0..t).map(|i| (offset + amplitude * (std::f64::consts::TAU * i as f64 / period).sin()) as f32).collect(), 1)
    }

    #[test]
    fn a_sine_peaks_in_its_bin_and_scale_and_offset_move_every_entry_by_a_constant() {
        let plan = SignaturePlan::new();
        // Period 8 steps: bin 32 / 8 = 4.
        let a = plan.signature(&sine(96, 8.0, 1.0, 0.0));
        assert_eq!(a.len(), PER_CHANNEL);
        let peak = (0..BINS).max_by(|&i, &j| a[i].total_cmp(&a[j])).unwrap();
        assert_eq!(peak, 4);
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
        let peak = (0..BINS).max_by(|&i, &j| x[i].total_cmp(&x[j])).unwrap();
        assert!((x[peak] - y[peak]).abs() < 0.05, "{} vs {}", x[peak], y[peak]);
    }
}
