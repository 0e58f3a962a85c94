//! Every loader on the real, published files in ../shared/data.

use touchstone_data::{shared, Partition, TaskKind};

macro_rules! data_or_skip {
    () => {
        match shared::data_dir() {
            Some(d) => d,
            None => return,
        }
    };
}

#[test]
fn uea_multivariate_basic_motions() {
    let d = data_or_skip!();
    let ds = touchstone_data::load(&format!("ts:{}/BasicMotions?modalities=acc:0-2,gyro:3-5", d.display())).unwrap();
    assert_eq!(ds.len(), 80);
    assert_eq!(ds.n_channels(), 6);
    assert_eq!((ds.min_len(), ds.max_len()), (100, 100));
    assert_eq!(ds.class_names, ["Standing", "Running", "Walking", "Badminton"]);
    assert_eq!(ds.partition_indices(Partition::Train).len(), 40);
    assert_eq!(ds.partition_indices(Partition::Test).len(), 40);
    assert_eq!(ds.class_counts(), vec![20; 4]);
    assert_eq!(ds.modalities.len(), 2);
    assert_eq!(ds.modalities[1].channels, vec![3, 4, 5]);
}

#[test]
fn uea_variable_length_japanese_vowels() {
    let d = data_or_skip!();
    let ds = touchstone_data::load(&format!("ts:{}/JapaneseVowels", d.display())).unwrap();
    assert_eq!(ds.len(), 640);
    assert_eq!(ds.n_channels(), 12);
    assert_eq!((ds.min_len(), ds.max_len()), (7, 29));
    assert_eq!(ds.n_classes(), 9);
    assert_eq!(ds.partition_indices(Partition::Train).len(), 270);
}

#[test]
fn ucr_univariate_sets() {
    let d = data_or_skip!();
    for (name, train, test, len, classes) in
        [("GunPoint", 50, 150, 150, 2), ("ArrowHead", 36, 175, 251, 3), ("ItalyPowerDemand", 67, 1029, 24, 2), ("OSULeaf", 200, 242, 427, 6)]
    {
        let ds = touchstone_data::load(&format!("ts:{}/{name}", d.display())).unwrap();
        assert_eq!(ds.partition_indices(Partition::Train).len(), train, "{name}");
        assert_eq!(ds.partition_indices(Partition::Test).len(), test, "{name}");
        assert_eq!((ds.min_len(), ds.max_len()), (len, len), "{name}");
        assert_eq!(ds.n_classes(), classes, "{name}");
        assert_eq!(ds.n_channels(), 1);
    }
    let ds = touchstone_data::load(&format!("ts:{}/PickupGestureWiimoteZ", d.display())).unwrap();
    assert_eq!(ds.len(), 100);
    assert_eq!((ds.min_len(), ds.max_len()), (29, 361));
    assert_eq!(ds.n_classes(), 10);
}

#[test]
fn tser_regression_covid() {
    let d = data_or_skip!();
    let ds = touchstone_data::load(&format!("ts:{}/Covid3Month", d.display())).unwrap();
    assert_eq!(ds.task, TaskKind::Regression);
    assert_eq!(ds.partition_indices(Partition::Train).len(), 140);
    assert_eq!(ds.partition_indices(Partition::Test).len(), 61);
    assert_eq!(ds.max_len(), 84);
    assert!(ds.samples.iter().all(|s| matches!(s.target, touchstone_data::Target::Real(v) if (0.0..=1.0).contains(&v))));
}

#[test]
fn vulpi_windows_partitions_and_resampled_wheel() {
    let d = data_or_skip!();
    let root = d.join("vulpi_terrain");
    let ds = touchstone_data::load(&format!("vulpi:{}", root.display())).unwrap();
    assert_eq!(ds.class_names, ["CONCRETE", "DIRT_ROAD", "PLOUGHED", "UNPLOUGHED"]);
    assert_eq!(ds.n_channels(), 10);
    assert_eq!((ds.min_len(), ds.max_len()), (85, 85), "1.7 s at 50 Hz");
    assert_eq!(ds.modalities.iter().map(|m| m.name.as_str()).collect::<Vec<_>>(), ["imu", "wheel"]);
    // Every window of a 5 s partition shares its group; a full partition gives 34 windows.
    let mut per_group = std::collections::BTreeMap::new();
    for s in &ds.samples {
        *per_group.entry(s.group.clone().unwrap()).or_insert(0) += 1;
    }
    assert_eq!(per_group["CONCRETE/run1/part0"], 34);
    assert!(per_group.len() > 150);
    // The first window of CONCRETE run 1 starts at the file's first IMU row (az ≈ 10.28), and the
    // wheel value at t = 0.02 s is the interpolation of pro_1 rows at 0 and 0.0667 s.
    let s0 = &ds.samples[0];
    assert!((s0.signal.at(0, 5) - 10.279377).abs() < 1e-5);
    let (v0, v1) = (0.467_364_4_f32, 0.559_204_4_f32);
    let want = v0 + (0.02 / 0.066_666_67) * (v1 - v0);
    assert!((s0.signal.at(1, 6) - want).abs() < 1e-4, "{} vs {want}", s0.signal.at(1, 6));
}

#[test]
fn vulpi_native_rates_keep_the_wheel_at_15_hz() {
    let d = data_or_skip!();
    let root = d.join("vulpi_terrain");
    let ds = touchstone_data::load(&format!("vulpi:{}?rates=native", root.display())).unwrap();
    let resampled = touchstone_data::load(&format!("vulpi:{}", root.display())).unwrap();
    assert_eq!(ds.len(), resampled.len(), "the same windows");
    assert_eq!(ds.n_channels(), 6);
    assert_eq!(ds.modality_names(), ["imu", "wheel"]);
    assert_eq!(ds.streams[0].channel_names, ["velL", "velR", "curL", "curR"]);
    // 1.7 s of a ~15 Hz service: 25 or 26 rows, never resampled to the IMU's 85.
    for s in &ds.samples {
        assert!((24..=27).contains(&s.streams[0].len()), "{} wheel rows", s.streams[0].len());
        assert_eq!(s.signal.len(), 85);
    }
    // The first window's first wheel row is pro_1's first row (t = 0), untouched; the IMU
    // channels equal the resampled set's.
    let s0 = &ds.samples[0];
    assert!((s0.streams[0].at(0, 0) - 0.467_364_4).abs() < 1e-6);
    assert_eq!(s0.signal.data, resampled.samples[0].signal.select(&[0, 1, 2, 3, 4, 5]).data);
    let imu_only = ds.with_modalities(&["wheel"]).unwrap();
    assert_eq!((imu_only.n_channels(), imu_only.streams.len()), (0, 1));
    assert!(touchstone_data::load(&format!("vulpi:{}?rates=fast", root.display())).unwrap_err().to_string().contains("rates"));
}

#[test]
fn icub_grasps_without_full_coke() {
    let d = data_or_skip!();
    let ds = touchstone_data::load(&format!("icub:{}/icub_grasp", d.display())).unwrap();
    assert_eq!(ds.len(), 203);
    assert_eq!(ds.n_classes(), 10);
    assert!(!ds.class_names.iter().any(|c| c == "full_coke"));
    assert_eq!(ds.n_channels(), 69);
    assert_eq!(ds.modalities[0].channels.len(), 9);
    assert_eq!(ds.modalities[1].channels.len(), 60);
    assert!(ds.min_len() >= 4 && ds.max_len() <= 24 && ds.min_len() < ds.max_len());
}

#[test]
fn bigs2_labels_and_unseen_object_split() {
    let d = data_or_skip!();
    let root = d.join("bigs_v2");
    let ds = touchstone_data::load(&format!("bigs2:{}", root.display())).unwrap();
    assert_eq!(ds.len(), 5831);
    assert_eq!(ds.partition_indices(Partition::Train).len(), 4682);
    assert_eq!(ds.partition_indices(Partition::Test).len(), 1149);
    assert_eq!(ds.class_counts(), vec![2888, 2943]);
    assert_eq!(ds.modalities.len(), 3);
    let train_objs: std::collections::BTreeSet<_> = ds.partition_indices(Partition::Train).iter().map(|&i| ds.samples[i].group.clone()).collect();
    let test_objs: std::collections::BTreeSet<_> = ds.partition_indices(Partition::Test).iter().map(|&i| ds.samples[i].group.clone()).collect();
    assert_eq!((train_objs.len(), test_objs.len()), (41, 10));
    assert!(train_objs.is_disjoint(&test_objs), "test objects are unseen");
    let obj = touchstone_data::load(&format!("bigs2:{}?label=object&split=pooled", root.display())).unwrap();
    assert_eq!(obj.n_classes(), 51);
    assert!(!obj.has_own_split());
    let palm = touchstone_data::load(&format!("bigs2:{}?label=palm", root.display())).unwrap();
    assert_eq!(palm.class_counts(), vec![1276 + 316, 2133 + 511, 1273 + 322]);
    assert!(touchstone_data::load(&format!("bigs2:{}?label=colour", root.display())).unwrap_err().to_string().contains("label="));
    // One palm orientation: its train and test file, all 51 objects.
    let down = touchstone_data::load(&format!("bigs2:{}?label=object&split=pooled&palm=down", root.display())).unwrap();
    assert_eq!((down.len(), down.n_classes()), (1276 + 316, 51));
    assert!(touchstone_data::load(&format!("bigs2:{}?palm=up", root.display())).unwrap_err().to_string().contains("expected down, 45 or side"));
}
