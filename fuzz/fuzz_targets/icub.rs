//! iCub grasp trials: input = one `<object>_<trial>.txt`, written for two objects.
#![no_main]
#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let p = common::parts(data, 2);
    let dir = common::scratch();
    common::put(&dir, "bottle_1.txt", p[0]);
    common::put(&dir, "can_1.txt", p[0]);
    common::load(&format!("icub:{}{}", dir.display(), common::query(p[1])));
});
