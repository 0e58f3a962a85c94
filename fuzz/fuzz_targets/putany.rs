//! PUTany pickles: input = the pickle.
#![no_main]
#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let dir = common::scratch();
    let f = common::put(&dir, "putany.pickle", data);
    common::load(&format!("putany:{}", f.display()));
});
