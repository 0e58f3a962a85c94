//! A compliant foot on a leg stepping onto terrain patches: 8 classes named after the PUTany
//! terrains, each a set of physical properties (our addition to the thesis; the project's default
//! demo data).
//!
//! The model (SI units, MJCF written per episode):
//! - a leg: a hip body carrying the robot's share of mass (the payload) on a forward slide, a
//!   vertical slide and a pitch hinge, each driven by a PD position servo; the vertical servo
//!   feeds forward the *nominal* weight only, so a payload change shows up in the forces;
//! - a 20 cm shank ending in an ankle body with the 6-axis force/torque sensor site, and a
//!   rubber-covered spherical foot on a short spring-damper slide along the shank (foot compliance);
//! - a terrain patch: a height field (roughness: random bumps, blades, rocks or tile grout, per
//!   class), its contact softness (solref time constant and damping ratio), friction, an optional
//!   soft layer (the patch on a spring-damper slide along its normal with a bottoming-out limit:
//!   sand, foam, carpet, grass, rubber) and an inclination.
//!
//! One step: the foot descends at the approach speed, lands, is loaded while the hip moves
//! forward and the leg pitches (the foot slips where the friction cannot hold it), then lifts off.
//! 160 samples of [Fx Fy Fz Tx Ty Tz] at 250 Hz, two modalities: force and torque, like PUTany.
//! Every class property is multiplied per episode by a factor drawn from `1 ± spread`, and the
//! approach speed, foot angle, stride, payload and sensor noise/bias are drawn per episode, so the
//! classes overlap and simple baselines do not separate them perfectly.

use crate::dataset::{provenance, GeneratedDataset, Labels};
use crate::params::{gaussian, ParamRange, Uniform};
use crate::runner::run_episodes;
use crate::{Divergence, Result, SimError};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use touchstone_data::formats::npz::{ChannelRef, Manifest, ManifestModality};
use touchstone_data::TaskKind;

/// Recorded samples per foot step.
pub const SAMPLES: usize = 160;
/// Channels: a force/torque sensor.
pub const CHANNELS: usize = 6;
/// The channels' names.
pub const CHANNEL_NAMES: [&str; CHANNELS] = ["Fx", "Fy", "Fz", "Tx", "Ty", "Tz"];
/// Height-field resolution (cells per side) over the 0.5 m × 0.5 m patch.
const HFIELD_CELLS: usize = 50;
const HFIELD_HALF: f64 = 0.25;

/// How the patch's surface is shaped.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Relief {
    /// Independent random heights per cell, smoothed over `cells` (fibres, blades, grain).
    Grain {
        /// Smoothing width, cells.
        cells: usize,
    },
    /// `count` round bumps (stones) of the given radius range.
    Stones {
        /// Stones on the patch.
        count: usize,
        /// Their radius range, m.
        radius: Uniform,
    },
    /// Flat tiles with grout grooves every `pitch` metres.
    Grout {
        /// Tile pitch, m.
        pitch: f64,
        /// Groove width, m.
        width: f64,
    },
}

/// The physical properties that define one terrain class (nominal values).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TerrainClass {
    /// The class's name.
    pub name: String,
    /// MuJoCo contact time constant (s) and damping ratio: how hard and how lossy the contact is.
    pub contact_timeconst: f64,
    /// MuJoCo contact damping ratio.
    pub contact_dampratio: f64,
    /// Sliding friction coefficient.
    pub friction: f64,
    /// Height-field amplitude (m) and the shape of the relief.
    pub roughness: f64,
    /// The shape of the relief.
    pub relief: Relief,
    /// Soft layer: spring (N/m), damping (N s/m), thickness before it bottoms out (m); `None` = rigid.
    pub layer: Option<[f64; 3]>,
    /// Largest inclination of the patch (rad, about both horizontal axes).
    pub max_incline: f64,
}

impl TerrainClass {
    fn new(name: &str, tc: f64, dr: f64, mu: f64, rough: f64, relief: Relief, layer: Option<[f64; 3]>, incline_deg: f64) -> Self {
        Self {
            name: name.into(),
            contact_timeconst: tc,
            contact_dampratio: dr,
            friction: mu,
            roughness: rough,
            relief,
            layer,
            max_incline: incline_deg.to_radians(),
        }
    }

    /// The eight default classes (PUTany's terrains).
    pub fn defaults() -> Vec<TerrainClass> {
        use Relief::*;
        vec![
            Self::new("carpet", 0.008, 1.0, 0.85, 0.0015, Grain { cells: 1 }, Some([15000.0, 120.0, 0.006]), 2.0),
            Self::new("artificial_grass", 0.006, 0.9, 0.70, 0.004, Grain { cells: 1 }, Some([7000.0, 70.0, 0.012]), 2.0),
            Self::new("rubber", 0.005, 0.5, 1.05, 0.0005, Grain { cells: 3 }, Some([40000.0, 40.0, 0.004]), 2.0),
            Self::new("sand", 0.012, 1.5, 0.60, 0.006, Grain { cells: 6 }, Some([3500.0, 350.0, 0.03]), 4.0),
            Self::new("foam", 0.008, 0.7, 0.80, 0.001, Grain { cells: 4 }, Some([1800.0, 12.0, 0.03]), 2.0),
            Self::new("rocks", 0.002, 1.0, 0.70, 0.02, Stones { count: 40, radius: Uniform::new(0.015, 0.04) }, None, 6.0),
            Self::new("ceramic_tiles", 0.002, 1.0, 0.50, 0.002, Grout { pitch: 0.1, width: 0.006 }, None, 2.0),
            Self::new("pvc", 0.003, 1.0, 0.38, 0.0003, Grain { cells: 2 }, None, 2.0),
        ]
    }
}

/// Per-episode nuisance ranges and the spread of the class properties.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TerrainRanges {
    /// Every class property is multiplied by a factor from `[1 - spread, 1 + spread]`.
    pub spread: f64,
    /// Foot descent speed, m/s.
    pub approach_speed: Uniform,
    /// Foot height above the surface at the start, m.
    pub start_height: Uniform,
    /// Leg pitch at touch-down, rad (it swings to −angle/2 during stance).
    pub foot_angle: Uniform,
    /// Forward hip travel during stance, m.
    pub stride: Uniform,
    /// Vertical servo target below the surface during stance, m.
    pub preload: Uniform,
    /// Mass carried by the leg (kg); the controller feeds forward `nominal_mass`.
    pub payload: Uniform,
    /// Mass the vertical servo compensates, kg.
    pub nominal_mass: f64,
    /// Foot pad spring along the shank, N/m.
    pub foot_stiffness: Uniform,
    /// Force white-noise SD (drawn per episode), N.
    pub force_noise: Uniform,
    /// Torque white-noise SD (drawn per episode), N m.
    pub torque_noise: Uniform,
    /// Force bias per axis, N.
    pub force_bias: Uniform,
    /// Torque bias per axis, N m.
    pub torque_bias: Uniform,
}

impl Default for TerrainRanges {
    fn default() -> Self {
        Self {
            spread: 0.3,
            approach_speed: Uniform::new(0.15, 0.35),
            start_height: Uniform::new(0.008, 0.02),
            foot_angle: Uniform::new(0.05, 0.3),
            stride: Uniform::new(0.02, 0.06),
            preload: Uniform::new(0.008, 0.02),
            payload: Uniform::new(2.5, 4.0),
            nominal_mass: 3.0,
            foot_stiffness: Uniform::new(15000.0, 25000.0),
            force_noise: Uniform::new(0.1, 0.5),
            torque_noise: Uniform::new(0.003, 0.015),
            force_bias: Uniform::new(-1.0, 1.0),
            torque_bias: Uniform::new(-0.03, 0.03),
        }
    }
}

impl TerrainRanges {
    /// The ranges as the manifest's parameter table.
    pub fn table(&self) -> Vec<ParamRange> {
        vec![
            ParamRange::new(
                "class_property_factor",
                Uniform::new(1.0 - self.spread, 1.0 + self.spread),
                "1",
                "factor on every class property (contact, friction, roughness, layer, incline)",
            ),
            ParamRange::new("approach_speed", self.approach_speed, "m/s", "foot descent speed"),
            ParamRange::new("start_height", self.start_height, "m", "foot height above the surface at the start"),
            ParamRange::new("foot_angle", self.foot_angle, "rad", "leg pitch at touch-down (it swings to -angle/2 during stance)"),
            ParamRange::new("stride", self.stride, "m", "forward hip travel during stance"),
            ParamRange::new("preload", self.preload, "m", "vertical servo target below the surface during stance"),
            ParamRange::new("payload", self.payload, "kg", "mass carried by the leg"),
            ParamRange::new("nominal_mass", Uniform::fixed(self.nominal_mass), "kg", "mass the vertical servo compensates (fixed)"),
            ParamRange::new("foot_stiffness", self.foot_stiffness, "N/m", "foot pad spring along the shank"),
            ParamRange::new("force_noise_sd", self.force_noise, "N", "force white noise SD (per episode)"),
            ParamRange::new("torque_noise_sd", self.torque_noise, "N m", "torque white noise SD (per episode)"),
            ParamRange::new("force_bias", self.force_bias, "N", "force bias per axis"),
            ParamRange::new("torque_bias", self.torque_bias, "N m", "torque bias per axis"),
        ]
    }
}

/// What `simulate terrain` generates.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TerrainConfig {
    /// The terrain classes, drawn in turn.
    pub classes: Vec<TerrainClass>,
    /// Foot steps to generate.
    pub episodes: usize,
    /// Seeds every draw: the same seed gives the same dataset.
    pub seed: u64,
    /// Worker threads (the dataset does not depend on it).
    pub threads: usize,
    /// Physics time step, s.
    pub timestep: f64,
    /// Physics steps per recorded sample (4 ms at 1 ms: 250 Hz).
    pub steps_per_sample: usize,
    /// The nuisance ranges and the class spread.
    pub ranges: TerrainRanges,
}

impl Default for TerrainConfig {
    fn default() -> Self {
        Self {
            classes: TerrainClass::defaults(),
            episodes: 4000,
            seed: 1,
            threads: std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
            timestep: 0.001,
            steps_per_sample: 4,
            ranges: TerrainRanges::default(),
        }
    }
}

/// One step's drawn parameters.
#[derive(Debug, Clone, Serialize)]
pub struct Step {
    /// The terrain class (index into the config's classes).
    pub class: usize,
    /// Contact time constant (s) and damping ratio.
    pub contact: [f64; 2],
    /// Friction coefficient.
    pub friction: f64,
    /// Height-field amplitude, m.
    pub roughness: f64,
    /// Soft layer: spring (N/m), damping (N s/m), thickness (m); `None`: rigid.
    pub layer: Option<[f64; 3]>,
    /// Inclination about the two horizontal axes, rad.
    pub incline: [f64; 2],
    /// Foot descent speed, m/s.
    pub approach_speed: f64,
    /// Start height, m.
    pub start_height: f64,
    /// Leg pitch at touch-down, rad.
    pub foot_angle: f64,
    /// Hip travel during stance, m.
    pub stride: f64,
    /// Servo target below the surface, m.
    pub preload: f64,
    /// Payload carried, kg.
    pub payload: f64,
    /// Foot pad spring, N/m.
    pub foot_stiffness: f64,
    /// Force noise SD, N.
    pub force_noise: f64,
    /// Torque noise SD, N m.
    pub torque_noise: f64,
    /// Bias of each channel.
    pub bias: [f64; CHANNELS],
    /// Height-field elevations in [0, 1], row-major `HFIELD_CELLS²`.
    #[serde(skip)]
    pub heights: Vec<f32>,
}

impl Step {
    /// Class of episode `index`: classes take turns, so the dataset is balanced.
    pub fn draw(cfg: &TerrainConfig, index: usize, rng: &mut impl Rng) -> Step {
        let r = &cfg.ranges;
        let class = index % cfg.classes.len();
        let c = &cfg.classes[class];
        let f = Uniform::new(1.0 - r.spread, 1.0 + r.spread);
        let factor = |rng: &mut _| f.sample(rng);
        let contact = [(c.contact_timeconst * factor(rng)).max(2.0 * cfg.timestep), c.contact_dampratio * factor(rng)];
        let friction = c.friction * factor(rng);
        let roughness = c.roughness * factor(rng);
        let layer = c.layer.map(|[k, d, depth]| [k * factor(rng), d * factor(rng), depth * factor(rng)]);
        let inc = Uniform::new(-c.max_incline, c.max_incline);
        let incline = [inc.sample(rng), inc.sample(rng)];
        let mut bias = [0.0; CHANNELS];
        for (i, b) in bias.iter_mut().enumerate() {
            *b = if i < 3 { r.force_bias.sample(rng) } else { r.torque_bias.sample(rng) };
        }
        let heights = relief(&c.relief, rng);
        Step {
            class,
            contact,
            friction,
            roughness,
            layer,
            incline,
            approach_speed: r.approach_speed.sample(rng),
            start_height: r.start_height.sample(rng),
            foot_angle: r.foot_angle.sample(rng),
            stride: r.stride.sample(rng),
            preload: r.preload.sample(rng),
            payload: r.payload.sample(rng),
            foot_stiffness: r.foot_stiffness.sample(rng),
            force_noise: r.force_noise.sample(rng),
            torque_noise: r.torque_noise.sample(rng),
            bias,
            heights,
        }
    }

    /// Adds the step's force/torque noise and bias to clean readings (row-major `[samples × 6]`).
    pub fn add_sensor_noise(&self, clean: &[f64], rng: &mut impl Rng) -> Vec<f32> {
        clean
            .iter()
            .enumerate()
            .map(|(i, &v)| {
                let c = i % CHANNELS;
                let sd = if c < 3 { self.force_noise } else { self.torque_noise };
                (v + self.bias[c] + sd * gaussian(rng)) as f32
            })
            .collect()
    }

    /// The MJCF model of this step's patch and leg.
    pub fn mjcf(&self, cfg: &TerrainConfig) -> String {
        let [tc, dr] = self.contact;
        let mu = self.friction;
        let rough = self.roughness.max(1e-5);
        let [ix, iy] = self.incline;
        let foot_c = 2.0 * 0.5 * (self.foot_stiffness * 0.05).sqrt();
        let layer_joint = match self.layer {
            Some([k, c, depth]) => format!(
                r#"<joint name="layer" type="slide" axis="0 0 1" stiffness="{k:.2}" damping="{c:.3}" range="{:.5} 0" limited="true" solreflimit="0.004 1"/>"#,
                -depth
            ),
            None => String::new(),
        };
        let mut xml = String::new();
        let _ = write!(
            xml,
            r#"<mujoco model="touchstone-terrain-foot">
  <compiler angle="radian"/>
  <option timestep="{dt}" integrator="implicitfast" cone="elliptic" gravity="0 0 -9.81"/>
  <asset>
    <hfield name="relief" nrow="{n}" ncol="{n}" size="{half} {half} {rough:.6} 0.01"/>
  </asset>
  <worldbody>
    <body name="patch" pos="0 0 {pz:.6}" euler="{ix:.5} {iy:.5} 0">
      {layer_joint}
      <geom name="ground" type="hfield" hfield="relief" mass="0.4" friction="{mu:.4} 0.005 0.0001" solref="{tc:.5} {dr:.4}" solmix="1000"/>
    </body>
    <body name="hip" pos="0 0 {hz:.6}" euler="0 {pitch0:.5} 0">
      <joint name="hip_x" type="slide" axis="1 0 0" damping="1"/>
      <joint name="hip_z" type="slide" axis="0 0 1" damping="1"/>
      <joint name="hip_pitch" type="hinge" axis="0 1 0" damping="0.05"/>
      <geom type="sphere" size="0.04" mass="{m:.4}" contype="0" conaffinity="0"/>
      <geom type="capsule" fromto="0 0 0 0 0 -0.18" size="0.012" mass="0.3" contype="0" conaffinity="0"/>
      <body name="ankle" pos="0 0 -0.2">
        <geom type="cylinder" size="0.02 0.01" mass="0.08" contype="0" conaffinity="0"/>
        <site name="ft" pos="0 0 0"/>
        <body name="foot" pos="0 0 -0.02">
          <joint name="foot_pad" type="slide" axis="0 0 1" stiffness="{fk:.1}" damping="{foot_c:.3}" range="-0.004 0.006" limited="true"/>
          <geom name="sole" type="sphere" size="0.025" mass="0.05" friction="0.1 0.005 0.0001" solref="0.004 1" solmix="0.001"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="servo_x" joint="hip_x" kp="3000" kv="150"/>
    <position name="servo_z" joint="hip_z" kp="1500" kv="90"/>
    <position name="servo_pitch" joint="hip_pitch" kp="30" kv="1"/>
    <motor name="weight_ff" joint="hip_z" gear="1"/>
  </actuator>
  <sensor>
    <force site="ft"/>
    <torque site="ft"/>
  </sensor>
</mujoco>
"#,
            dt = cfg.timestep,
            n = HFIELD_CELLS,
            half = HFIELD_HALF,
            pz = -0.5 * rough,
            m = self.payload,
            fk = self.foot_stiffness,
            hz = 0.245 + 0.5 * rough + self.start_height,
            pitch0 = self.foot_angle,
        );
        xml
    }

    /// Servo targets (hip x, hip z, pitch joint) at time `t`, relative to the start pose: the
    /// foot `start_height` above the top of the relief, the leg pitched by `foot_angle`.
    pub fn targets(&self, t: f64) -> [f64; 3] {
        const T_LIFT: f64 = 0.45;
        const T_STANCE: f64 = 0.12;
        const LIFT_SPEED: f64 = 0.3;
        // Lowest target: `preload` below the mean surface, which lies half the relief below its top.
        let bottom = -(self.start_height + 0.5 * self.roughness + self.preload);
        let z = if t < T_LIFT { (-self.approach_speed * t).max(bottom) } else { (bottom + LIFT_SPEED * (t - T_LIFT)).min(0.01) };
        let s = ((t - T_STANCE) / (T_LIFT - T_STANCE)).clamp(0.0, 1.0);
        [self.stride * s, z, -1.5 * self.foot_angle * s]
    }
}

/// Height-field elevations in [0, 1] for one episode.
fn relief(relief: &Relief, rng: &mut impl Rng) -> Vec<f32> {
    let n = HFIELD_CELLS;
    let cell = 2.0 * HFIELD_HALF / (n - 1) as f64;
    let mut h = vec![0.0f64; n * n];
    match *relief {
        Relief::Grain { cells } => {
            let raw: Vec<f64> = (0..n * n).map(|_| rng.random::<f64>()).collect();
            let w = cells.max(1) as isize / 2;
            for r in 0..n as isize {
                for c in 0..n as isize {
                    let (mut s, mut k) = (0.0, 0.0);
                    for dr in -w..=w {
                        for dc in -w..=w {
                            let (rr, cc) = (r + dr, c + dc);
                            if rr >= 0 && cc >= 0 && rr < n as isize && cc < n as isize {
                                s += raw[rr as usize * n + cc as usize];
                                k += 1.0;
                            }
                        }
                    }
                    h[r as usize * n + c as usize] = s / k;
                }
            }
        }
        Relief::Stones { count, radius } => {
            for _ in 0..count {
                let (cx, cy) = (rng.random_range(-HFIELD_HALF..HFIELD_HALF), rng.random_range(-HFIELD_HALF..HFIELD_HALF));
                let rad = radius.sample(rng);
                let height = rng.random_range(0.4..1.0);
                for r in 0..n {
                    for c in 0..n {
                        let (x, y) = (-HFIELD_HALF + c as f64 * cell, -HFIELD_HALF + r as f64 * cell);
                        let d2 = ((x - cx).powi(2) + (y - cy).powi(2)) / (rad * rad);
                        if d2 < 1.0 {
                            let v = height * (1.0 - d2).sqrt();
                            let e = &mut h[r * n + c];
                            *e = e.max(v);
                        }
                    }
                }
            }
        }
        Relief::Grout { pitch, width } => {
            let (px, py) = (rng.random_range(0.0..pitch), rng.random_range(0.0..pitch));
            for r in 0..n {
                for c in 0..n {
                    let (x, y) = (c as f64 * cell + px, r as f64 * cell + py);
                    let groove = (x % pitch) < width || (y % pitch) < width;
                    h[r * n + c] = if groove { 0.0 } else { 0.9 + 0.1 * rng.random::<f64>() };
                }
            }
        }
    }
    let (lo, hi) = h.iter().fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    let span = (hi - lo).max(1e-12);
    h.into_iter().map(|v| ((v - lo) / span) as f32).collect()
}

/// Simulates one step: `[SAMPLES × CHANNELS]` force/torque readings with sensor noise.
#[cfg(feature = "mujoco")]
pub fn simulate(step: &Step, cfg: &TerrainConfig, rng: &mut impl Rng) -> Result<std::result::Result<Vec<f32>, Divergence>> {
    let mut model = crate::mj::compile(&step.mjcf(cfg))?;
    model.hfield_data_mut().copy_from_slice(&step.heights);
    let weight = cfg.ranges.nominal_mass * 9.81;
    let clean = crate::mj::record(&model, SAMPLES, cfg.steps_per_sample, |t, _, ctrl| {
        let [x, z, pitch] = step.targets(t);
        ctrl.copy_from_slice(&[x, z, pitch, weight]);
    });
    Ok(clean.map(|c| step.add_sensor_noise(&c, rng)))
}

/// Without the `mujoco` feature: always [`SimError::NoMujoco`].
#[cfg(not(feature = "mujoco"))]
pub fn simulate(_: &Step, _: &TerrainConfig, _: &mut impl Rng) -> Result<std::result::Result<Vec<f32>, Divergence>> {
    Err(SimError::NoMujoco)
}

/// Generates `cfg.episodes` steps as a classification dataset (force and torque modalities).
pub fn generate(cfg: &TerrainConfig, progress: &(dyn Fn(usize) + Sync)) -> Result<GeneratedDataset> {
    if cfg.classes.len() < 2 || cfg.episodes == 0 {
        return Err(SimError::Invalid("need at least two terrain classes and one episode".into()));
    }
    let (episodes, stats) = run_episodes(cfg.episodes, cfg.seed, cfg.threads, progress, |rng, i| {
        let step = Step::draw(cfg, i, rng);
        Ok(simulate(&step, cfg, rng)?.map(|signal| (signal, step.class as i64)))
    })?;
    let signals: Vec<Vec<f32>> = episodes.iter().map(|e| e.0.clone()).collect();
    let y: Vec<i64> = episodes.iter().map(|e| e.1).collect();
    #[derive(Serialize)]
    struct Extra<'a> {
        sample_rate_hz: f64,
        timestep_s: f64,
        parameters: Vec<ParamRange>,
        classes: &'a [TerrainClass],
    }
    let simulation = provenance(
        "touchstone simulate terrain",
        cfg.seed,
        &stats,
        Extra {
            sample_rate_hz: 1.0 / (cfg.timestep * cfg.steps_per_sample as f64),
            timestep_s: cfg.timestep,
            parameters: cfg.ranges.table(),
            classes: &cfg.classes,
        },
    )?;
    let modality = |name: &str, chans: &[&str]| ManifestModality {
        name: name.into(),
        channels: chans.iter().map(|c| ChannelRef::Name(c.to_string())).collect(),
    };
    let manifest = Manifest {
        name: Some("sim-terrain".into()),
        task: Some(TaskKind::Classification),
        channels: Some(CHANNEL_NAMES.iter().map(|s| s.to_string()).collect()),
        classes: Some(cfg.classes.iter().map(|c| c.name.clone()).collect()),
        modalities: vec![modality("force", &["Fx", "Fy", "Fz"]), modality("torque", &["Tx", "Ty", "Tz"])],
        group_names: None,
        simulation: Some(simulation),
        images: Vec::new(),
    };
    Ok(GeneratedDataset { x: GeneratedDataset::stack(&signals, SAMPLES, CHANNELS), y: Labels::Classes(y), groups: None, manifest, stats })
}
