//! `.ts` (UEA/UCR) files: input = the file, then a spec query.
#![no_main]
#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let p = common::parts(data, 2);
    let dir = common::scratch();
    let f = common::put(&dir, "x.ts", p[0]);
    common::load(&format!("ts:{}{}", f.display(), common::query(p[1])));
});
