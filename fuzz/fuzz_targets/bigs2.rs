//! BiGS V2 grasps: input = a train CSV, a test CSV, then a spec query (written for every palm).
#![no_main]
#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let p = common::parts(data, 3);
    let dir = common::scratch();
    for palm in ["down", "side", "45"] {
        common::put(&dir, &format!("bts3v2_palm_{palm}.csv"), p[0]);
        common::put(&dir, &format!("bts3v2_palm_{palm}_test.csv"), p[1]);
    }
    common::load(&format!("bigs2:{}{}", dir.display(), common::query(p[2])));
});
