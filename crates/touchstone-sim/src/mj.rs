//! The thin layer over `mujoco-rs` shared by both generators.

use crate::{Divergence, Result, SimError};
use mujoco_rs::prelude::*;
use std::sync::Once;

pub fn version() -> String {
    // SAFETY: mj_versionString returns a pointer to a static NUL-terminated string.
    unsafe { std::ffi::CStr::from_ptr(mujoco_rs::mujoco_c::mj_versionString()) }
        .to_string_lossy()
        .into_owned()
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
