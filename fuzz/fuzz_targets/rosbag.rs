//! ROS 2 bags: input = an `.mcap` storage file, then a spec query; the bag is written under two
//! classes, and the query's options (topics, clock, rates, windows) are fuzzed too.
#![no_main]
#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let p = common::parts(data, 2);
    let dir = common::scratch();
    for class in ["GRASS", "SAND"] {
        common::put(&dir, &format!("{class}/run_1.mcap"), p[0]);
    }
    common::load(&format!("rosbag:{}{}", dir.display(), common::query(p[1])));
});
