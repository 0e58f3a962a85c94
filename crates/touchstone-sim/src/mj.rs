//! The thin layer over `mujoco-rs` shared by both generators.

use crate::{Divergence, Result, SimError};
use mujoco_rs::prelude::*;
use std::sync::Once;

pub fn version() -> String {
    // SAFETY: mj_versionString returns a pointer to a static NUL-terminated string.
    unsafe { std::ffi::CStr::from_ptr(mujoco_rs::mujoco_c::mj_versionString()) }.to_string_lossy().into_owned()
}

fn quiet(_: &MjLogMessage) {}

/// Compiles an MJCF string. MuJoCo's own warning printout is silenced: divergence is detected
/// from the warning counters (see [`check`]) and the episode re-drawn, so the text is noise.
pub fn compile(xml: &str) -> Result<MjModel> {
    static HOOK: Once = Once::new();
    // SAFETY: runs once, before any simulation in this process uses the log handler.
    HOOK.call_once(|| unsafe { set_log_handler(quiet) });
    MjModel::from_xml_string(xml).map_err(|e| SimError::Model(e.to_string()))
}

/// `Err` when MuJoCo flagged a bad acceleration/instability (it resets the state by itself and
/// carries on, so the episode would silently contain a jump) or a reading is not finite.
pub fn check(data: &mujoco_rs::mujoco_c::mjData, readings: &[f64]) -> std::result::Result<(), Divergence> {
    for w in [MjtWarning::mjWARN_BADQACC, MjtWarning::mjWARN_BADQPOS, MjtWarning::mjWARN_BADQVEL] {
        if data.warning[w as usize].number > 0 {
            return Err(Divergence(format!("MuJoCo warning {w:?} at t = {:.3} s", data.time)));
        }
    }
    if let Some(i) = readings.iter().position(|v| !v.is_finite()) {
        return Err(Divergence(format!("non-finite sensor reading (index {i}) at t = {:.3} s", data.time)));
    }
    Ok(())
}

/// Steps `model` for `samples` × `steps_per_sample` physics steps, calling `control(time, sample,
/// ctrl)` before every step, and records the sensor readings at the end of each sample window
/// (row-major `[samples × nsensordata]`). A diverged run comes back as `Err`.
pub fn record(
    model: &MjModel,
    samples: usize,
    steps_per_sample: usize,
    mut control: impl FnMut(f64, usize, &mut [f64]),
) -> std::result::Result<Vec<f64>, Divergence> {
    let mut data = model.make_data();
    let mut out = Vec::new();
    for s in 0..samples {
        for _ in 0..steps_per_sample {
            let t = data.time();
            control(t, s, data.ctrl_mut());
            data.step();
        }
        let reading = data.sensordata();
        check(data.ffi(), reading)?;
        out.extend_from_slice(reading);
    }
    Ok(out)
}
