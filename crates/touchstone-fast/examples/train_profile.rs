//! The fast training engine alone, for a profiler: `perf record cargo run --release -p
//! touchstone-fast --example train_profile -- [MODEL] [STEPS]` runs STEPS forward + backward +
//! AdamW steps of MODEL (default haptr2-light) on a 160 × 6 input, 8 classes, two modalities,
//! batch 64 (the shape of `docs/results/roofline.md`) and prints samples/s.

fn main() {
    let mut args = std::env::args().skip(1);
    let model = args.next().unwrap_or_else(|| "haptr2-light".into());
    let steps: usize = args.next().map_or(200, |s| s.parse().expect("STEPS: a whole number"));
    let name = touchstone_nn::registry::ModelName::parse(&model).expect("MODEL: a registered HAPTR / HAPTR2 name");
    let cfg = name.config(160, 6, 8, vec![(0..3).collect(), (3..6).collect()]);
    let per_s = touchstone_fast::train::step_throughput(&cfg, 64, steps, 42).expect("a model the fast engine trains (HAPTR, HAPTR2)");
    println!("{model}: {per_s:.0} samples/s (batch 64, median of {steps} steps)");
}
