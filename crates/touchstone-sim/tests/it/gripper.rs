//! The soft-gripper generator against real MuJoCo: the signals carry the stiffness, nothing
//! diverges silently, and a dataset is reproducible and readable by the rest of the project.
#![cfg(feature = "mujoco")]

use touchstone_sim::dataset::Labels;
use touchstone_sim::gripper::{self, GripperConfig, GripperRanges, Shape};
use touchstone_sim::params::Uniform;

fn reals(y: &Labels) -> &[f32] {
    match y {
        Labels::Reals(v) => v,
        Labels::Classes(_) => panic!("gripper data is a regression set"),
    }
}

/// Hold-phase |a| and |ω| of `n` episodes with k drawn inside each of 10 bins. The other
/// parameters are drawn from the same RNG streams in every bin (the draws after k are identical),
/// so the difference between bins is the effect of k alone.
fn paired_bins(shape: Shape, n: usize) -> Vec<(f64, f64)> {
    let full = GripperRanges::default().stiffness;
    let width = (full.high - full.low) / 10.0;
    (0..10)
        .map(|b| {
            let mut cfg = GripperConfig { shapes: vec![shape], episodes: n, seed: 11, ..Default::default() };
            cfg.ranges.stiffness = Uniform::new(full.low + b as f64 * width, full.low + (b + 1) as f64 * width);
            let ds = gripper::generate(&cfg, &|_| {}).unwrap();
            let p = gripper::k_bin_profile(&ds.x, reals(&ds.y), &cfg.ranges, 1);
            (p[0].mean_abs_acc, p[0].mean_abs_gyro)
        })
        .collect()
}

fn strictly_monotonic(v: &[f64]) -> bool {
    v.windows(2).all(|w| w[1] > w[0]) || v.windows(2).all(|w| w[1] < w[0])
}

#[test]
fn hold_phase_motion_changes_monotonically_with_k_for_every_shape() {
    for shape in Shape::ALL {
        let bins = paired_bins(shape, 12);
        let acc: Vec<f64> = bins.iter().map(|b| b.0).collect();
        let gyro: Vec<f64> = bins.iter().map(|b| b.1).collect();
        println!("{shape:?}: |a| {acc:.4?}\n{shape:?}: |w| {gyro:.4?}");
        assert!(strictly_monotonic(&acc), "{shape:?}: hold-phase mean |a| is not monotonic in k: {acc:?}");
        assert!(strictly_monotonic(&gyro), "{shape:?}: hold-phase mean |w| is not monotonic in k: {gyro:?}");
        // A softer object lets the fingers close further: more tilt, so more |a| off the gravity axis.
        assert!(acc[0] > acc[9], "{shape:?}: softest bin should tilt the fingers most: {acc:?}");
    }
}

#[test]
fn a_dataset_is_reproducible_whatever_the_thread_count_and_has_no_non_finite_value() {
    let base = GripperConfig { shapes: vec![Shape::Ball, Shape::Box, Shape::Cylinder], episodes: 24, seed: 5, ..Default::default() };
    let one = gripper::generate(&GripperConfig { threads: 1, ..base.clone() }, &|_| {}).unwrap();
    let two = gripper::generate(&GripperConfig { threads: 2, ..base.clone() }, &|_| {}).unwrap();
    assert_eq!(one.x, two.x, "thread count changed the data");
    assert_eq!(reals(&one.y), reals(&two.y));
    assert!(one.x.iter().all(|v| v.is_finite()));
    assert_eq!(one.x.dim(), (24, gripper::SAMPLES, gripper::CHANNELS));
    for &k in reals(&one.y) {
        assert!(base.ranges.stiffness.contains(k as f64), "k = {k} outside the configured range");
    }
    // Shapes take turns, so groups cycle 0, 1, 2.
    assert_eq!(&one.groups.as_ref().unwrap()[..6], &[0, 1, 2, 0, 1, 2]);
    let other = gripper::generate(&GripperConfig { seed: 6, ..base }, &|_| {}).unwrap();
    assert_ne!(one.x, other.x, "another seed gave the same data");
}

#[test]
fn written_dataset_loads_as_npz_dir_with_shapes_as_groups_and_the_parameter_table() {
    let cfg = GripperConfig { shapes: vec![Shape::Box, Shape::Ball], episodes: 6, seed: 2, ..Default::default() };
    let ds = gripper::generate(&cfg, &|_| {}).unwrap();
    let dir = tempfile::tempdir().unwrap();
    touchstone_sim::write_dataset(dir.path(), &ds).unwrap();
    let loaded = touchstone_data::load(&format!("npz:{}", dir.path().display())).unwrap();
    assert_eq!(loaded.task, touchstone_data::TaskKind::Regression);
    assert_eq!(loaded.len(), 6);
    assert_eq!(loaded.n_channels(), 12);
    assert_eq!(loaded.samples[0].group.as_deref(), Some("box"));
    assert_eq!(loaded.samples[1].group.as_deref(), Some("ball"));
    assert_eq!(loaded.modalities.iter().map(|m| m.name.as_str()).collect::<Vec<_>>(), ["imu_L", "imu_R"]);
    match &loaded.samples[3].target {
        touchstone_data::Target::Real(k) => assert_eq!(*k, reals(&ds.y)[3]),
        t => panic!("expected a real target, got {t:?}"),
    }
    let manifest = std::fs::read_to_string(dir.path().join("data.toml")).unwrap();
    for name in ["stiffness_k", "size_scale", "pad_mass", "flexure_stiffness", "acc_noise_sd", "gyro_bias", "timing_jitter"] {
        assert!(manifest.contains(&format!("name = \"{name}\"")), "manifest lacks the range of {name}");
    }
    assert!(manifest.contains("MuJoCo 3.17.0"), "manifest does not name the engine");
}

#[test]
fn diverging_physics_is_detected_and_never_kept() {
    // A 20 ms step with a stiff 4 g pad: ω·dt ≫ 2, MuJoCo blows up. Every draw diverges, so the
    // generator must fail with a clear error instead of writing reset or NaN episodes.
    let mut cfg = GripperConfig { shapes: vec![Shape::Ball], episodes: 1, seed: 1, timestep: 0.02, steps_per_sample: 2, ..Default::default() };
    cfg.ranges.stiffness = Uniform::new(1400.0, 1400.0);
    cfg.ranges.pad_mass = Uniform::new(0.001, 0.001);
    let err = gripper::generate(&cfg, &|_| {}).err().expect("a diverging model must not produce a dataset");
    let msg = err.to_string();
    assert!(msg.contains("diverged"), "{msg}");
}
