//! A model folder and a sample: input = `model.json`, `model.bpk`, then a CSV sample, run through
//! `predict` as the CLI runs it. Seeds are real trained models (fuzz/seeds.sh); most mutants of
//! the weights fail the checksum, so the seeds also carry manifests without `weights_sha256` to
//! let mutated weights reach burn's reader.
#![no_main]
#[path = "common.rs"]
mod common;

use touchstone_eval::predict::{run, PredictOptions};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let p = common::parts(data, 3);
    let dir = common::scratch();
    common::put(&dir, "m/model.json", p[0]);
    common::put(&dir, "m/model.bpk", p[1]);
    let sample = common::put(&dir, "sample.csv", p[2]);
    let o = PredictOptions { model: dir.join("m"), input: sample.display().to_string(), stream: false, stride: None, out: None, crop_longer: true };
    let mut out = Vec::new();
    let _ = run(&o, std::io::empty(), &mut out);
});
