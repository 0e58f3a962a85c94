//! QCAT legged-robot terrain: input = a `_legSensors_raw.csv`, its `_legSensors_imu.csv`, then a
//! spec query (written for two terrains).
#![no_main]
#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let p = common::parts(data, 3);
    let dir = common::scratch();
    for terrain in [0, 1] {
        common::put(&dir, &format!("{terrain}_1_legSensors_raw.csv"), p[0]);
        common::put(&dir, &format!("{terrain}_1_legSensors_imu.csv"), p[1]);
    }
    common::load(&format!("qcat:{}{}", dir.display(), common::query(p[2])));
});
