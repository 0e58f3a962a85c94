//! The terrain generator against real MuJoCo: balanced, reproducible, physically sensible, and
//! not trivially separable.
#![cfg(feature = "mujoco")]

use ndarray::Array3;
use touchstone_sim::dataset::Labels;
use touchstone_sim::terrain::{self, TerrainConfig, CHANNELS, SAMPLES};

fn classes(y: &Labels) -> &[i64] {
    match y {
        Labels::Classes(v) => v,
        Labels::Reals(_) => panic!("terrain data is a classification set"),
    }
}

/// Mean |Fx| / |Fz| over the stance samples (|Fz| above 5 N) of one episode.
fn traction_ratio(x: &Array3<f32>, i: usize) -> Option<f64> {
    let (mut s, mut n) = (0.0, 0);
    for t in 0..SAMPLES {
        let (fx, fz) = (x[[i, t, 0]] as f64, x[[i, t, 2]] as f64);
        if fz.abs() > 5.0 {
            s += fx.abs() / fz.abs();
            n += 1;
        }
    }
    (n > 10).then(|| s / n as f64)
}

/// Per-channel mean, SD, min and max: the features of a nearest-centroid baseline.
fn features(x: &Array3<f32>, i: usize) -> Vec<f64> {
    let mut f = Vec::new();
    for c in 0..CHANNELS {
        let v: Vec<f64> = (0..SAMPLES).map(|t| x[[i, t, c]] as f64).collect();
        let m = v.iter().sum::<f64>() / v.len() as f64;
        let sd = (v.iter().map(|a| (a - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
        f.extend([m, sd, v.iter().cloned().fold(f64::MAX, f64::min), v.iter().cloned().fold(f64::MIN, f64::max)]);
    }
    f
}

#[test]
fn terrain_set_is_balanced_reproducible_physical_and_not_trivially_separable() {
    let cfg = TerrainConfig { episodes: 640, seed: 3, ..Default::default() };
    let ds = terrain::generate(&cfg, &|_| {}).unwrap();
    let y = classes(&ds.y);
    assert_eq!(ds.x.dim(), (640, SAMPLES, CHANNELS));
    assert!(ds.x.iter().all(|v| v.is_finite()));
    for k in 0..8 {
        assert_eq!(y.iter().filter(|&&c| c == k).count(), 80, "class {k} is not balanced");
    }
    let again = terrain::generate(&TerrainConfig { threads: 1, ..cfg.clone() }, &|_| {}).unwrap();
    assert_eq!(ds.x, again.x, "the same seed gave other data");

    // Physics: while the foot is dragged, |Fx|/|Fz| tracks the friction coefficient, so the
    // slipperiest class (PVC, μ 0.38) has the lowest traction ratio and rubber (μ 1.05) the highest.
    let names: Vec<&str> = cfg.classes.iter().map(|c| c.name.as_str()).collect();
    let ratio = |name: &str| {
        let k = names.iter().position(|n| *n == name).unwrap() as i64;
        let v: Vec<f64> = (0..640).filter(|&i| y[i] == k).filter_map(|i| traction_ratio(&ds.x, i)).collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    let (pvc, tiles, rubber) = (ratio("pvc"), ratio("ceramic_tiles"), ratio("rubber"));
    println!("traction ratio: pvc {pvc:.3}, ceramic tiles {tiles:.3}, rubber {rubber:.3}");
    assert!(pvc < tiles && tiles < rubber, "traction should follow friction: pvc {pvc}, tiles {tiles}, rubber {rubber}");

    // A nearest-centroid baseline on summary statistics: far above chance (0.125), far from perfect.
    let feats: Vec<Vec<f64>> = (0..640).map(|i| features(&ds.x, i)).collect();
    let dim = feats[0].len();
    // Classes take turns (episode i is class i % 8): every fourth round of 8 is the test set.
    let train: Vec<usize> = (0..640).filter(|i| (i / 8) % 4 != 0).collect();
    let test: Vec<usize> = (0..640).filter(|i| (i / 8) % 4 == 0).collect();
    let mut mean = vec![0.0; dim];
    let mut sd = vec![0.0; dim];
    for &i in &train {
        for d in 0..dim {
            mean[d] += feats[i][d] / train.len() as f64;
        }
    }
    for &i in &train {
        for d in 0..dim {
            sd[d] += (feats[i][d] - mean[d]).powi(2) / train.len() as f64;
        }
    }
    let z = |i: usize| -> Vec<f64> { (0..dim).map(|d| (feats[i][d] - mean[d]) / sd[d].sqrt().max(1e-9)).collect() };
    let mut centroids = vec![vec![0.0; dim]; 8];
    for &i in &train {
        let zi = z(i);
        for d in 0..dim {
            centroids[y[i] as usize][d] += zi[d] / 60.0;
        }
    }
    let correct = test
        .iter()
        .filter(|&&i| {
            let zi = z(i);
            let best = (0..8)
                .min_by(|&a, &b| {
                    let da: f64 = (0..dim).map(|d| (zi[d] - centroids[a][d]).powi(2)).sum();
                    let db: f64 = (0..dim).map(|d| (zi[d] - centroids[b][d]).powi(2)).sum();
                    da.partial_cmp(&db).unwrap()
                })
                .unwrap();
            best as i64 == y[i]
        })
        .count();
    let acc = correct as f64 / test.len() as f64;
    println!("nearest-centroid baseline accuracy {acc:.3}");
    assert!(acc > 0.3 && acc < 0.9, "baseline accuracy {acc}: the task should be learnable but not trivial");
}

#[test]
fn written_terrain_set_loads_with_force_and_torque_modalities() {
    let cfg = TerrainConfig { episodes: 16, seed: 1, ..Default::default() };
    let ds = terrain::generate(&cfg, &|_| {}).unwrap();
    let dir = tempfile::tempdir().unwrap();
    touchstone_sim::write_dataset(dir.path(), &ds).unwrap();
    let loaded = touchstone_data::load(&format!("npz:{}", dir.path().display())).unwrap();
    assert_eq!(loaded.class_names, ["carpet", "artificial_grass", "rubber", "sand", "foam", "rocks", "ceramic_tiles", "pvc"]);
    assert_eq!(loaded.channel_names, ["Fx", "Fy", "Fz", "Tx", "Ty", "Tz"]);
    let mods: Vec<(&str, &[usize])> = loaded.modalities.iter().map(|m| (m.name.as_str(), m.channels.as_slice())).collect();
    assert_eq!(mods, [("force", &[0usize, 1, 2][..]), ("torque", &[3usize, 4, 5][..])]);
    let manifest = std::fs::read_to_string(dir.path().join("data.toml")).unwrap();
    for name in ["class_property_factor", "approach_speed", "payload", "force_noise_sd", "contact_timeconst", "friction"] {
        assert!(manifest.contains(name), "manifest lacks {name}");
    }
}
