//! Inputs that were accepted silently (issue 18, cases 14–16): each is now a one-line error
//! that names the file and what was expected.

use ndarray::Array3;
use std::path::Path;
use touchstone_data::formats::npz::{self, ChannelRef, Manifest, ManifestModality, WriteTargets};

fn err(spec: &str) -> String {
    touchstone_data::load(spec).expect_err("should be rejected").to_string()
}

fn write(dir: &Path, name: &str, text: &str) {
    let p = dir.join(name);
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    std::fs::write(p, text).unwrap();
}

#[test]
fn ts_train_and_test_files_must_agree_and_class_names_must_be_distinct() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().join("Mixed");
    write(&d, "Mixed_TRAIN.ts", "@classLabel true a b\n@data\n1,2,3:a\n4,5,6:b\n");
    write(&d, "Mixed_TEST.ts", "@targetLabel true\n@data\n1,2,3:0.5\n");
    let e = err(&format!("ts:{}", d.display()));
    assert!(e.contains("Mixed_TEST.ts") && e.contains("TRAIN file"), "{e}");
    let p = dir.path().join("dup.ts");
    std::fs::write(&p, "@classLabel true a b a\n@data\n1,2,3:a\n4,5,6:b\n").unwrap();
    let e = err(&format!("ts:{}", p.display()));
    assert!(e.contains("dup.ts") && e.contains("`a` twice"), "{e}");
}

/// One class folder of a Vulpi layout: 12 s of a 50 Hz IMU and the given wheel rows.
fn vulpi_with_wheel(dir: &Path, wheel_rows: &[(f32, f32)]) {
    let mut imu = String::from("time,wx,wy,wz,ax,ay,az\n");
    for i in 0..600 {
        imu += &format!("{},0.1,0.2,0.3,0.4,0.5,9.8\n", i as f32 * 0.02);
    }
    let mut pro = String::from("time,velL,velR,curL,curR\n");
    for (t, v) in wheel_rows {
        pro += &format!("{t},{v},1,2,3\n");
    }
    for class in ["A", "B"] {
        write(dir, &format!("{class}/imu_1.csv"), &imu);
        write(dir, &format!("{class}/pro_1.csv"), &pro);
    }
}

#[test]
fn vulpi_wheel_rows_that_miss_the_imu_span_are_named() {
    let late = tempfile::tempdir().unwrap();
    vulpi_with_wheel(late.path(), &(0..200).map(|i| (1000.0 + i as f32 * 0.0625, i as f32)).collect::<Vec<_>>());
    let e = err(&format!("vulpi:{}", late.path().display()));
    assert!(e.contains("pro_1.csv") && e.contains("do not span"), "{e}");
    let one = tempfile::tempdir().unwrap();
    vulpi_with_wheel(one.path(), &[(0.0, 1.0)]);
    let e = err(&format!("vulpi:{}", one.path().display()));
    assert!(e.contains("pro_1.csv") && e.contains("1 wheel rows"), "{e}");
}

fn npz_with(dir: &Path, channels: &[&str], modalities: Vec<(&str, Vec<ChannelRef>)>) -> String {
    let x = Array3::from_shape_fn((4, 5, channels.len()), |(i, t, c)| (i + t + c) as f32);
    let manifest = Manifest {
        channels: Some(channels.iter().map(|s| s.to_string()).collect()),
        modalities: modalities.into_iter().map(|(name, channels)| ManifestModality { name: name.into(), channels }).collect(),
        ..Default::default()
    };
    npz::write(dir, &x, WriteTargets::Classes(&[0, 1, 0, 1]), None, &manifest).unwrap();
    format!("npz:{}", dir.display())
}

#[test]
fn npz_manifests_get_the_checks_of_a_modalities_option() {
    use ChannelRef::{Index, Name};
    let d = tempfile::tempdir().unwrap();
    let spec = npz_with(d.path(), &["a", "b", "c"], vec![("x", vec![Index(0), Index(1)]), ("y", vec![Index(1), Index(2)])]);
    assert!(err(&spec).contains("both claim channel 1"));
    let spec = npz_with(d.path(), &["a", "b", "c"], vec![("x", vec![Index(0), Name("a".into())])]);
    assert!(err(&spec).contains("lists channel 0 twice"));
    let spec = npz_with(d.path(), &["a", "b", "c"], vec![("x", vec![Index(0)]), ("x", vec![Index(1)])]);
    assert!(err(&spec).contains("modality `x` is declared twice"));
    let spec = npz_with(d.path(), &["a", "a", "c"], vec![]);
    assert!(err(&spec).contains("channel name `a` appears twice"));
    // The option form: a range far beyond the channels is refused before it is built.
    let spec = npz_with(d.path(), &["a", "b", "c"], vec![]);
    assert!(err(&format!("{spec}?modalities=a:0-18446744073709551615")).contains("names channel 18446744073709551615"));
}
