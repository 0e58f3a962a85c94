//! Vulpi/BorealTC terrain runs: input = `imu_N.csv`, `pro_N.csv`, then a spec query; the run is
//! written under two terrain classes so that a valid run loads as a two-class dataset.
#![no_main]
#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let p = common::parts(data, 3);
    let dir = common::scratch();
    for class in ["GRASS", "SAND"] {
        common::put(&dir, &format!("{class}/imu_1.csv"), p[0]);
        common::put(&dir, &format!("{class}/pro_1.csv"), p[1]);
    }
    common::load(&format!("vulpi:{}{}", dir.display(), common::query(p[2])));
});
