//! `.npz` + `data.toml`: input = the archive, the manifest, then a spec query.
#![no_main]
#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let p = common::parts(data, 3);
    let dir = common::scratch();
    let f = common::put(&dir, "data.npz", p[0]);
    common::put(&dir, "data.toml", p[1]);
    common::load(&format!("npz:{}{}", f.display(), common::query(p[2])));
});
