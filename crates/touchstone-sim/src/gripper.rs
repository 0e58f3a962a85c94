//! A two-finger under-actuated soft gripper squeezing an object of stiffness k (thesis ch. 2.4.3).
//!
//! The model (SI units, written as MJCF from the episode's parameters):
//! - a fixed palm with the fingers pointing down, so each finger closes in a vertical plane that
//!   contains gravity: a held squeeze tilts the finger and the accelerometer sees it (a finger
//!   closing in a horizontal plane would carry the stiffness only in short transients);
//! - each finger is a chain of three 3 cm links (the two distal ones touch the object through a
//!   rounded pad across the finger, so every shape meets the finger at a point, never along a
//!   degenerate line that would make the contact rock): a proximal pivot (soft spring) and two elastic
//!   flexure hinges (spring-dampers), plus a small twist hinge (about the finger axis) and a small
//!   yaw hinge at the distal link, whose ranges are configurable, so the motion is not exactly planar;
//! - one spatial tendon per finger along its inner face, 1 cm from the pivot, pulled by a
//!   tension actuator with a first-order lag (a current-limited drive: a stiff position servo
//!   would dictate the finger's rotation whatever k is);
//! - the object: a fixed core (ball, box or upright cylinder) with one compliant pad per finger,
//!   a copy of the shape on a slide joint whose spring is 2k N/m, so the two pads in series give
//!   the object stiffness k in N/m. MuJoCo's contact softness (solref) is mass-normalised, not
//!   N/m, so it is kept stiff and the label lives in a real joint spring;
//! - one IMU (accelerometer + gyroscope) per finger at 3/4 of its length, on the back face.
//!
//! One episode: the object is there, the gripper closes at sample 20 and squeezes harder and harder, opens at half
//! the episode (sample 100, both ± timing jitter); 200 samples, one per 35 ms, of
//! [ax ay az wx wy wz] for the left then the right finger (12 channels).

use crate::dataset::{provenance, GeneratedDataset, Labels};
use crate::params::{gaussian, ParamRange, Uniform};
use crate::runner::run_episodes;
use crate::{Divergence, Result, SimError};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use touchstone_data::formats::npz::{ChannelRef, Manifest, ManifestModality};
use touchstone_data::TaskKind;

/// The shape of a squeezed object.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    /// A sphere.
    Ball,
    /// A box.
    Box,
    /// A cylinder.
    Cylinder,
}

impl Shape {
    /// Every shape, in name order.
    pub const ALL: [Shape; 3] = [Shape::Ball, Shape::Box, Shape::Cylinder];
    /// The shape's name (`ball`, `box`, `cylinder`).
    pub fn name(self) -> &'static str {
        match self {
            Shape::Ball => "ball",
            Shape::Box => "box",
            Shape::Cylinder => "cylinder",
        }
    }
    /// The shape called `s`, or an error listing the names.
    pub fn parse(s: &str) -> Result<Shape> {
        Shape::ALL
            .into_iter()
            .find(|x| x.name() == s)
            .ok_or_else(|| SimError::Invalid(format!("unknown shape `{s}`: expected ball, box or cylinder")))
    }
    /// MJCF geom type and half-sizes before the per-episode size scale.
    fn geom(self) -> (&'static str, [f64; 3]) {
        match self {
            Shape::Ball => ("sphere", [0.030, 0.0, 0.0]),
            Shape::Box => ("box", [0.022, 0.026, 0.025]),
            Shape::Cylinder => ("cylinder", [0.027, 0.030, 0.0]),
        }
    }
}

/// Recorded samples per episode.
pub const SAMPLES: usize = 200;
/// Channels: an accelerometer and a gyroscope on each finger.
pub const CHANNELS: usize = 12;
/// The channels' names (left and right finger IMU: `a` acceleration, `w` angular rate).
pub const CHANNEL_NAMES: [&str; CHANNELS] = ["L_ax", "L_ay", "L_az", "L_wx", "L_wy", "L_wz", "R_ax", "R_ay", "R_az", "R_wx", "R_wy", "R_wz"];
/// Nominal sample at which the tendon starts pulling, and at which it lets go (half the episode).
pub const CLOSE_AT: usize = 20;
/// Nominal sample at which the tendon lets go.
pub const OPEN_AT: usize = 100;
/// Samples over which the tension rises to half the squeeze force (0.35 s).
pub const CLOSE_RAMP: usize = 10;

/// Every randomised quantity and its range. Defaults are documented in the manifest.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GripperRanges {
    /// The label: object stiffness (two pads of 2k in series), N/m.
    pub stiffness: Uniform,
    /// Object size factor on the nominal shape.
    pub size_scale: Uniform,
    /// Mass of each compliant pad (the object's mass), kg.
    pub pad_mass: Uniform,
    /// Finger proximal pivot spring, N m/rad.
    pub pivot_stiffness: Uniform,
    /// Finger flexure hinge springs (each hinge drawn), N m/rad.
    pub flexure_stiffness: Uniform,
    /// Finger hinge damping, N m s/rad.
    pub hinge_damping: Uniform,
    /// Tendon tension during the squeeze, N.
    pub tendon_force: Uniform,
    /// Object offset towards one finger, m.
    pub object_offset_x: Uniform,
    /// Object offset along the fingers, m.
    pub object_offset_z: Uniform,
    /// Accelerometer white-noise SD (drawn per episode), m/s².
    pub acc_noise: Uniform,
    /// Gyroscope white-noise SD (drawn per episode), rad/s.
    pub gyro_noise: Uniform,
    /// Accelerometer bias per axis, m/s².
    pub acc_bias: Uniform,
    /// Gyroscope bias per axis, rad/s.
    pub gyro_bias: Uniform,
    /// Shift of the close and open commands, in samples (drawn as integers).
    pub timing_jitter: Uniform,
    /// Range of the distal twist (roll about the finger axis) and yaw hinges, rad.
    pub twist_range: f64,
    /// Range of the distal yaw hinge, rad.
    pub yaw_range: f64,
}

impl Default for GripperRanges {
    fn default() -> Self {
        Self {
            stiffness: Uniform::new(300.0, 1400.0),
            size_scale: Uniform::new(0.95, 1.05),
            pad_mass: Uniform::new(0.003, 0.006),
            pivot_stiffness: Uniform::new(0.045, 0.055),
            flexure_stiffness: Uniform::new(1.1, 1.3),
            hinge_damping: Uniform::new(0.001, 0.002),
            tendon_force: Uniform::new(24.0, 26.0),
            object_offset_x: Uniform::new(-0.0015, 0.0015),
            object_offset_z: Uniform::new(-0.004, 0.004),
            acc_noise: Uniform::new(0.01, 0.05),
            gyro_noise: Uniform::new(0.002, 0.01),
            acc_bias: Uniform::new(-0.05, 0.05),
            gyro_bias: Uniform::new(-0.005, 0.005),
            timing_jitter: Uniform::new(-2.0, 2.0),
            twist_range: 0.01,
            yaw_range: 0.01,
        }
    }
}

impl GripperRanges {
    /// The ranges as the manifest's parameter table.
    pub fn table(&self) -> Vec<ParamRange> {
        vec![
            ParamRange::new("stiffness_k", self.stiffness, "N/m", "label: object stiffness (two pads of 2k in series)"),
            ParamRange::new("size_scale", self.size_scale, "1", "object size factor on the nominal shape"),
            ParamRange::new("pad_mass", self.pad_mass, "kg", "mass of each compliant pad (object mass)"),
            ParamRange::new("pivot_stiffness", self.pivot_stiffness, "N m/rad", "finger proximal pivot spring"),
            ParamRange::new("flexure_stiffness", self.flexure_stiffness, "N m/rad", "finger flexure hinge springs (each hinge drawn)"),
            ParamRange::new("hinge_damping", self.hinge_damping, "N m s/rad", "finger hinge damping"),
            ParamRange::new("tendon_force", self.tendon_force, "N", "tendon tension during the squeeze"),
            ParamRange::new("object_offset_x", self.object_offset_x, "m", "object offset towards one finger"),
            ParamRange::new("object_offset_z", self.object_offset_z, "m", "object offset along the fingers"),
            ParamRange::new("acc_noise_sd", self.acc_noise, "m/s^2", "accelerometer white noise SD (per episode)"),
            ParamRange::new("gyro_noise_sd", self.gyro_noise, "rad/s", "gyroscope white noise SD (per episode)"),
            ParamRange::new("acc_bias", self.acc_bias, "m/s^2", "accelerometer bias per axis"),
            ParamRange::new("gyro_bias", self.gyro_bias, "rad/s", "gyroscope bias per axis"),
            ParamRange::new("timing_jitter", self.timing_jitter, "samples", "shift of the close and open commands"),
            ParamRange::new("twist_range", Uniform::fixed(self.twist_range), "rad", "distal twist hinge range (fixed)"),
            ParamRange::new("yaw_range", Uniform::fixed(self.yaw_range), "rad", "distal yaw hinge range (fixed)"),
        ]
    }
}

/// What `simulate gripper` generates.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GripperConfig {
    /// Object shapes, drawn in turn.
    pub shapes: Vec<Shape>,
    /// Episodes (squeezes) to generate.
    pub episodes: usize,
    /// Seeds every draw: the same seed gives the same dataset.
    pub seed: u64,
    /// Worker threads (the dataset does not depend on it).
    pub threads: usize,
    /// Physics time step, s.
    pub timestep: f64,
    /// Physics steps per recorded sample (35 ms at 1 ms).
    pub steps_per_sample: usize,
    /// The randomised parameters' ranges.
    pub ranges: GripperRanges,
}

impl GripperConfig {
    /// A second simulated domain with shifted physics, the stand-in for a "real" gripper in
    /// sim-to-real experiments: stiffer fingers (flexures +25 %, pivot +20 %), noisier and more
    /// biased IMUs, and a finer physics step (0.8 ms; 44 steps ≈ the same 35 ms per sample).
    pub fn shifted_domain(self) -> GripperConfig {
        let r = self.ranges;
        GripperConfig {
            timestep: 0.0008,
            steps_per_sample: 44,
            ranges: GripperRanges {
                flexure_stiffness: Uniform::new(1.4, 1.6),
                pivot_stiffness: Uniform::new(0.055, 0.065),
                acc_noise: Uniform::new(0.05, 0.12),
                gyro_noise: Uniform::new(0.01, 0.03),
                acc_bias: Uniform::new(-0.2, 0.2),
                gyro_bias: Uniform::new(-0.02, 0.02),
                ..r
            },
            ..self
        }
    }
}

impl Default for GripperConfig {
    fn default() -> Self {
        Self {
            shapes: vec![Shape::Box],
            episodes: 5000,
            seed: 1,
            threads: std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
            timestep: 0.001,
            steps_per_sample: 35,
            ranges: GripperRanges::default(),
        }
    }
}

/// One episode's drawn parameters.
#[derive(Debug, Clone, Serialize)]
pub struct Episode {
    /// The object's shape.
    pub shape: Shape,
    /// The object's stiffness (the label), N/m.
    pub k: f64,
    /// Object size factor.
    pub size_scale: f64,
    /// Mass of each pad, kg.
    pub pad_mass: f64,
    /// Each finger's pivot spring, N m/rad.
    pub pivot_stiffness: [f64; 2],
    /// Each finger's two flexure springs, N m/rad.
    pub flexure_stiffness: [[f64; 2]; 2],
    /// Hinge damping, N m s/rad.
    pub hinge_damping: f64,
    /// Tendon tension, N.
    pub tendon_force: f64,
    /// Object offset (towards a finger, along the fingers), m.
    pub offset: [f64; 2],
    /// Accelerometer noise SD, m/s².
    pub acc_noise: f64,
    /// Gyroscope noise SD, rad/s.
    pub gyro_noise: f64,
    /// Bias of each channel.
    pub bias: [f64; CHANNELS],
    /// Sample at which the tendon starts pulling.
    pub close_at: usize,
    /// Sample at which it lets go.
    pub open_at: usize,
    /// Distal twist hinge range, rad.
    pub twist_range: f64,
    /// Distal yaw hinge range, rad.
    pub yaw_range: f64,
}

impl Episode {
    /// Shape of episode `index`: the shapes take turns, so every shape gets the same share.
    pub fn draw(cfg: &GripperConfig, index: usize, rng: &mut impl Rng) -> Episode {
        let r = &cfg.ranges;
        let shape = cfg.shapes[index % cfg.shapes.len()];
        let mut bias = [0.0; CHANNELS];
        for (c, b) in bias.iter_mut().enumerate() {
            *b = if c % 6 < 3 { r.acc_bias.sample(rng) } else { r.gyro_bias.sample(rng) };
        }
        let jitter = |rng: &mut _| r.timing_jitter.sample(rng).round() as i64;
        Episode {
            shape,
            k: r.stiffness.sample(rng),
            size_scale: r.size_scale.sample(rng),
            pad_mass: r.pad_mass.sample(rng),
            pivot_stiffness: [r.pivot_stiffness.sample(rng), r.pivot_stiffness.sample(rng)],
            flexure_stiffness: [
                [r.flexure_stiffness.sample(rng), r.flexure_stiffness.sample(rng)],
                [r.flexure_stiffness.sample(rng), r.flexure_stiffness.sample(rng)],
            ],
            hinge_damping: r.hinge_damping.sample(rng),
            tendon_force: r.tendon_force.sample(rng),
            offset: [r.object_offset_x.sample(rng), r.object_offset_z.sample(rng)],
            acc_noise: r.acc_noise.sample(rng),
            gyro_noise: r.gyro_noise.sample(rng),
            bias,
            close_at: (CLOSE_AT as i64 + jitter(rng)) as usize,
            open_at: (OPEN_AT as i64 + jitter(rng)) as usize,
            twist_range: r.twist_range,
            yaw_range: r.yaw_range,
        }
    }

    /// The MJCF model of this episode.
    pub fn mjcf(&self, timestep: f64) -> String {
        let (gtype, base) = self.shape.geom();
        let size: Vec<f64> = base.iter().map(|v| v * self.size_scale).collect();
        let size_attr = match self.shape {
            Shape::Ball => format!("{:.5}", size[0]),
            Shape::Box => format!("{:.5} {:.5} {:.5}", size[0], size[1], size[2]),
            Shape::Cylinder => format!("{:.5} {:.5}", size[0], size[1]),
        };
        // Pads: each a copy of the shape on a slide towards the object centre. Spring 2k per pad,
        // damping at a ratio of about 0.3 of the pad's own mass-spring.
        let pad_k = 2.0 * self.k;
        let pad_c = 0.6 * (pad_k * self.pad_mass).sqrt();
        let mut xml = String::new();
        let _ = write!(
            xml,
            r#"<mujoco model="touchstone-soft-gripper">
  <compiler angle="radian"/>
  <option timestep="{timestep}" integrator="implicitfast" cone="elliptic" gravity="0 0 -9.81"/>
  <default>
    <geom contype="0" conaffinity="0" friction="0.8 0.005 0.0001" solref="0.002 1" solimp="0.95 0.99 0.001"/>
  </default>
  <worldbody>
    <body name="palm" pos="0 0 0.3">
      <geom type="box" size="0.06 0.015 0.008" pos="0 0 0.008" mass="0.1"/>
      <site name="anchor_l" pos="-0.035 0 0.01"/>
      <site name="anchor_r" pos="0.035 0 0.01"/>
"#
        );
        for (f, side) in [(0usize, "l"), (1, "r")] {
            let sx = if f == 0 { 1.0 } else { -1.0 }; // +x points to the object for the left finger
            let axis = if f == 0 { "0 -1 0" } else { "0 1 0" }; // positive angle closes the finger
            let bits = if f == 0 { 2 } else { 4 };
            let d = self.hinge_damping;
            let [s2, s3] = self.flexure_stiffness[f];
            let _ = write!(
                xml,
                r#"      <body name="{side}1" pos="{x0:.4} 0 0">
        <joint name="{side}_pivot" type="hinge" axis="{axis}" stiffness="{s1:.5}" damping="{d:.5}" range="-0.05 1.2" limited="true"/>
        <geom type="box" size="0.006 0.01 0.015" pos="0 0 -0.015" mass="0.008" contype="{bits}" conaffinity="{bits}"/>
        <site name="pull_{side}" pos="{px:.4} 0 -0.03"/>
        <body name="{side}2" pos="0 0 -0.03">
          <joint name="{side}_flex1" type="hinge" axis="{axis}" stiffness="{s2:.5}" damping="{d:.5}" range="-0.3 0.8" limited="true"/>
          <geom type="box" size="0.006 0.01 0.015" pos="0 0 -0.015" mass="0.008"/>
          <geom type="capsule" fromto="{fx:.4} -0.008 -0.015 {fx:.4} 0.008 -0.015" size="0.004" mass="0.001" contype="{bits}" conaffinity="{bits}"/>
          <body name="{side}3" pos="0 0 -0.03">
            <joint name="{side}_flex2" type="hinge" axis="{axis}" stiffness="{s3:.5}" damping="{d:.5}" range="-0.3 0.8" limited="true"/>
            <joint name="{side}_twist" type="hinge" axis="0 0 1" stiffness="0.05" damping="0.0005" range="{tw_lo} {tw}" limited="true"/>
            <joint name="{side}_yaw" type="hinge" axis="1 0 0" stiffness="0.05" damping="0.0005" range="{yw_lo} {yw}" limited="true"/>
            <geom type="box" size="0.006 0.01 0.015" pos="0 0 -0.015" mass="0.008"/>
            <geom type="capsule" fromto="{fx:.4} -0.008 -0.015 {fx:.4} 0.008 -0.015" size="0.004" mass="0.001" contype="{bits}" conaffinity="{bits}"/>
            <site name="imu_{side}" pos="{ix:.4} 0 -0.0075"/>
          </body>
        </body>
      </body>
"#,
                x0 = -0.045 * sx,
                s1 = self.pivot_stiffness[f],
                px = 0.01 * sx,
                ix = -0.006 * sx,
                fx = 0.006 * sx,
                tw = self.twist_range,
                tw_lo = -self.twist_range,
                yw = self.yaw_range,
                yw_lo = -self.yaw_range,
            );
        }
        let _ = write!(
            xml,
            r#"    </body>
    <body name="object" pos="{ox:.5} 0 {oz:.5}">
      <geom type="{gtype}" size="{size_attr}" rgba="0.6 0.6 0.6 0.3"/>
      <body name="pad_l">
        <joint name="pad_l" type="slide" axis="1 0 0" stiffness="{pad_k:.3}" damping="{pad_c:.5}" range="0 0.015" limited="true"/>
        <geom type="{gtype}" size="{size_attr}" mass="{m:.5}" contype="2" conaffinity="2"/>
      </body>
      <body name="pad_r">
        <joint name="pad_r" type="slide" axis="-1 0 0" stiffness="{pad_k:.3}" damping="{pad_c:.5}" range="0 0.015" limited="true"/>
        <geom type="{gtype}" size="{size_attr}" mass="{m:.5}" contype="4" conaffinity="4"/>
      </body>
    </body>
  </worldbody>
  <tendon>
    <spatial name="tendon_l"><site site="anchor_l"/><site site="pull_l"/></spatial>
    <spatial name="tendon_r"><site site="anchor_r"/><site site="pull_r"/></spatial>
  </tendon>
  <actuator>
    <general name="pull_l" tendon="tendon_l" dyntype="filter" dynprm="0.05" gainprm="-1" ctrlrange="0 40" ctrllimited="true"/>
    <general name="pull_r" tendon="tendon_r" dyntype="filter" dynprm="0.05" gainprm="-1" ctrlrange="0 40" ctrllimited="true"/>
  </actuator>
  <sensor>
    <accelerometer site="imu_l"/>
    <gyro site="imu_l"/>
    <accelerometer site="imu_r"/>
    <gyro site="imu_r"/>
  </sensor>
</mujoco>
"#,
            ox = self.offset[0],
            oz = 0.3 - 0.065 + self.offset[1],
            m = self.pad_mass,
        );
        xml
    }

    /// Tendon tension command at sample `s`: from `close_at` a 0.35 s ramp to half the squeeze
    /// force (the fingers close on the object), then a slow squeeze up to the full force until
    /// `open_at`, then a 0.35 s release. During the squeeze the fingers keep moving at a rate set
    /// by the object's compliance, so the gyroscopes carry k too, not only the held tilt.
    pub fn tension(&self, s: usize) -> f64 {
        const RAMP: f64 = CLOSE_RAMP as f64;
        let f = self.tendon_force;
        if s < self.close_at {
            0.0
        } else if s < self.open_at {
            let t = (s - self.close_at) as f64;
            if t < RAMP {
                0.5 * f * t / RAMP
            } else {
                let squeeze = (self.open_at - self.close_at) as f64 - RAMP;
                f * (0.5 + 0.5 * (t - RAMP) / squeeze)
            }
        } else {
            f * (1.0 - (s - self.open_at) as f64 / RAMP).max(0.0)
        }
    }

    /// Adds the episode's IMU noise and bias to clean readings (row-major `[samples × 12]`).
    pub fn add_sensor_noise(&self, clean: &[f64], rng: &mut impl Rng) -> Vec<f32> {
        clean
            .iter()
            .enumerate()
            .map(|(i, &v)| {
                let c = i % CHANNELS;
                let sd = if c % 6 < 3 { self.acc_noise } else { self.gyro_noise };
                (v + self.bias[c] + sd * gaussian(rng)) as f32
            })
            .collect()
    }
}

/// Samples of the hold phase: from the end of the closing ramp (plus two samples for the contact
/// impact to ring down) to the open command, less the largest timing jitter on either side, so
/// every episode is holding and squeezing the object throughout.
pub fn hold_phase(ranges: &GripperRanges) -> std::ops::Range<usize> {
    let j = ranges.timing_jitter.low.abs().max(ranges.timing_jitter.high.abs()).ceil() as usize;
    CLOSE_AT + CLOSE_RAMP + 2 + j..OPEN_AT - j
}

/// Hold-phase statistics of the episodes whose k falls in one bin.
#[derive(Debug, Clone, Serialize)]
pub struct KBin {
    /// Lowest stiffness of the bin, N/m.
    pub k_low: f64,
    /// Highest stiffness of the bin, N/m.
    pub k_high: f64,
    /// Episodes in the bin.
    pub episodes: usize,
    /// Mean of |a| over the hold phase and the six accelerometer channels, m/s².
    pub mean_abs_acc: f64,
    /// Mean of |ω| over the hold phase and the six gyroscope channels, rad/s.
    pub mean_abs_gyro: f64,
}

/// Splits `range` into `bins` equal k-bins and averages each bin's hold-phase |a| and |ω|
/// (`x` is `[episodes, SAMPLES, CHANNELS]`).
pub fn k_bin_profile(x: &ndarray::Array3<f32>, k: &[f32], ranges: &GripperRanges, bins: usize) -> Vec<KBin> {
    let hold = hold_phase(ranges);
    let (lo, hi) = (ranges.stiffness.low, ranges.stiffness.high);
    let width = (hi - lo) / bins as f64;
    let mut acc = vec![(0usize, 0.0f64, 0.0f64); bins];
    for (i, &ki) in k.iter().enumerate() {
        let b = (((ki as f64 - lo) / width).floor().max(0.0) as usize).min(bins - 1);
        let (mut a, mut w) = (0.0, 0.0);
        for s in hold.clone() {
            for c in 0..CHANNELS {
                let v = (x[[i, s, c]] as f64).abs();
                if c % 6 < 3 {
                    a += v
                } else {
                    w += v
                }
            }
        }
        let n = (hold.len() * CHANNELS / 2) as f64;
        acc[b].0 += 1;
        acc[b].1 += a / n;
        acc[b].2 += w / n;
    }
    acc.iter()
        .enumerate()
        .map(|(b, &(n, a, w))| KBin {
            k_low: lo + b as f64 * width,
            k_high: lo + (b + 1) as f64 * width,
            episodes: n,
            mean_abs_acc: if n > 0 { a / n as f64 } else { f64::NAN },
            mean_abs_gyro: if n > 0 { w / n as f64 } else { f64::NAN },
        })
        .collect()
}

/// Simulates one episode: `[SAMPLES × CHANNELS]` row-major IMU readings with sensor noise.
#[cfg(feature = "mujoco")]
pub fn simulate(ep: &Episode, cfg: &GripperConfig, rng: &mut impl Rng) -> Result<std::result::Result<Vec<f32>, Divergence>> {
    let model = crate::mj::compile(&ep.mjcf(cfg.timestep))?;
    let clean = crate::mj::record(&model, SAMPLES, cfg.steps_per_sample, |_, s, ctrl| ctrl.fill(ep.tension(s)));
    Ok(clean.map(|c| ep.add_sensor_noise(&c, rng)))
}

/// Without the `mujoco` feature: always [`SimError::NoMujoco`].
#[cfg(not(feature = "mujoco"))]
pub fn simulate(_: &Episode, _: &GripperConfig, _: &mut impl Rng) -> Result<std::result::Result<Vec<f32>, Divergence>> {
    Err(SimError::NoMujoco)
}

/// Generates `cfg.episodes` episodes as a regression dataset (label k in N/m, group = shape).
pub fn generate(cfg: &GripperConfig, progress: &(dyn Fn(usize) + Sync)) -> Result<GeneratedDataset> {
    if cfg.shapes.is_empty() || cfg.episodes == 0 {
        return Err(SimError::Invalid("need at least one shape and one episode".into()));
    }
    let (episodes, stats) = run_episodes(cfg.episodes, cfg.seed, cfg.threads, progress, |rng, i| {
        let ep = Episode::draw(cfg, i, rng);
        Ok(simulate(&ep, cfg, rng)?.map(|signal| (signal, ep.k as f32, ep.shape)))
    })?;
    let signals: Vec<Vec<f32>> = episodes.iter().map(|e| e.0.clone()).collect();
    let y: Vec<f32> = episodes.iter().map(|e| e.1).collect();
    let shape_names: Vec<String> = cfg.shapes.iter().map(|s| s.name().to_string()).collect();
    let groups: Vec<i64> = episodes.iter().map(|e| cfg.shapes.iter().position(|s| *s == e.2).unwrap() as i64).collect();
    #[derive(Serialize)]
    struct Extra<'a> {
        sample_period_s: f64,
        timestep_s: f64,
        close_at_sample: usize,
        open_at_sample: usize,
        shapes: &'a [String],
        parameters: Vec<ParamRange>,
    }
    let simulation = provenance(
        "touchstone simulate gripper",
        cfg.seed,
        &stats,
        Extra {
            sample_period_s: cfg.timestep * cfg.steps_per_sample as f64,
            timestep_s: cfg.timestep,
            close_at_sample: CLOSE_AT,
            open_at_sample: OPEN_AT,
            shapes: &shape_names,
            parameters: cfg.ranges.table(),
        },
    )?;
    let imu = |side: &str| ManifestModality {
        name: format!("imu_{side}"),
        channels: CHANNEL_NAMES.iter().filter(|c| c.starts_with(side)).map(|c| ChannelRef::Name(c.to_string())).collect(),
    };
    let manifest = Manifest {
        name: Some(format!("sim-gripper-{}", shape_names.join("-"))),
        task: Some(TaskKind::Regression),
        channels: Some(CHANNEL_NAMES.iter().map(|s| s.to_string()).collect()),
        classes: None,
        modalities: vec![imu("L"), imu("R")],
        group_names: Some(shape_names),
        simulation: Some(simulation),
        images: Vec::new(),
    };
    Ok(GeneratedDataset { x: GeneratedDataset::stack(&signals, SAMPLES, CHANNELS), y: Labels::Reals(y), groups: Some(groups), manifest, stats })
}
