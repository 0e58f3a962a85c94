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

/// A `.npy` member: a version-1 header for `shape` of `descr`, then `payload` bytes.
fn npy(descr: &str, shape: &str, payload: usize) -> Vec<u8> {
    let mut dict = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    while (10 + dict.len() + 1) % 64 != 0 {
        dict.push(' ');
    }
    dict.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((dict.len() as u16).to_le_bytes());
    out.extend(dict.as_bytes());
    out.extend(std::iter::repeat_n(0u8, payload));
    out
}

fn npz_of(path: &Path, members: &[(&str, Vec<u8>)]) {
    use std::io::Write;
    let mut z = zip::ZipWriter::new(std::fs::File::create(path).unwrap());
    let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for (name, bytes) in members {
        z.start_file(*name, opts).unwrap();
        z.write_all(bytes).unwrap();
    }
    z.finish().unwrap();
}

#[test]
fn npz_sizes_are_checked_before_anything_is_allocated() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("data.npz");
    // A header claiming 10^12 × 50 × 6 floats (1.2 PB) over 16 bytes of data.
    npz_of(&p, &[("x.npy", npy("<f4", "(1000000000000, 50, 6)", 16)), ("y.npy", npy("<i8", "(2,)", 16))]);
    let e = err(&format!("npz:{}", p.display()));
    assert!(e.contains("x.npy") && e.contains("describes 1200000000000000 bytes") && e.contains("holds 16"), "{e}");
    // A wrong byte count is named as such (it read as "incorrect descriptor").
    npz_of(&p, &[("x.npy", npy("<f4", "(2, 3, 1)", 20)), ("y.npy", npy("<i8", "(2,)", 16))]);
    let e = err(&format!("npz:{}", p.display()));
    assert!(e.contains("describes 24 bytes") && e.contains("holds 20"), "{e}");
    // A class index of 2^62 without a `classes` list.
    let x = Array3::<f32>::zeros((2, 3, 1));
    let d = dir.path().join("huge-y");
    npz::write(&d, &x, WriteTargets::Classes(&[0, 1 << 62]), None, &Manifest::default()).unwrap();
    let e = err(&format!("npz:{}", d.display()));
    assert!(e.contains("class index 4611686018427387904") && e.contains("at most 100000"), "{e}");
}

#[test]
fn npz_task_multilabel_is_read_as_the_docs_spelled_it() {
    let d = tempfile::tempdir().unwrap();
    let spec = npz_with(d.path(), &["a", "b"], vec![]);
    let toml_path = d.path().join("data.toml");
    let text = std::fs::read_to_string(&toml_path).unwrap();
    let parsed: Manifest = toml::from_str(&format!("task = \"multilabel\"\n{text}")).unwrap();
    assert_eq!(parsed.task, Some(touchstone_data::TaskKind::MultiLabel));
    assert!(touchstone_data::load(&spec).is_ok());
}

#[test]
fn npz_targets_that_contradict_the_manifest_are_refused() {
    let d = tempfile::tempdir().unwrap();
    let x = Array3::<f32>::zeros((4, 3, 1));
    // Float targets with a classes list used to become regression without a word.
    let classes = Manifest { classes: Some(vec!["grass".into(), "sand".into()]), ..Default::default() };
    npz::write(d.path(), &x, WriteTargets::Reals(&[0.0, 1.0, 0.0, 1.0]), None, &classes).unwrap();
    let e = err(&format!("npz:{}", d.path().display()));
    assert!(e.contains("data.toml") && e.contains("lists classes but `y` holds floats"), "{e}");
    // Multi-label indicators with fewer or more columns than labels named.
    let labels = Manifest { classes: Some((0..4).map(|i| format!("l{i}")).collect()), ..Default::default() };
    for cols in [1, 3] {
        let y = ndarray::Array2::<u8>::from_shape_fn((4, cols), |(i, j)| ((i + j) % 2) as u8);
        npz::write(d.path(), &x, WriteTargets::Labels(&y), None, &labels).unwrap();
        let e = err(&format!("npz:{}", d.path().display()));
        assert!(e.contains("data.toml") && e.contains(&format!("lists 4 labels but `y` has {cols} label columns")), "{e}");
    }
}

#[test]
fn vulpi_one_run_number_written_twice_is_refused_and_a_lone_padded_run_loads() {
    let dir = tempfile::tempdir().unwrap();
    vulpi_with_wheel(dir.path(), &(0..200).map(|i| (i as f32 * 0.0625, i as f32)).collect::<Vec<_>>());
    let spec = format!("vulpi:{}", dir.path().display());
    let runs = touchstone_data::load(&spec).unwrap().len();
    for class in ["A", "B"] {
        std::fs::rename(dir.path().join(format!("{class}/imu_1.csv")), dir.path().join(format!("{class}/imu_01.csv"))).unwrap();
        std::fs::rename(dir.path().join(format!("{class}/pro_1.csv")), dir.path().join(format!("{class}/pro_01.csv"))).unwrap();
    }
    assert_eq!(touchstone_data::load(&spec).unwrap().len(), runs, "imu_01.csv pairs with pro_01.csv");
    std::fs::copy(dir.path().join("A/imu_01.csv"), dir.path().join("A/imu_1.csv")).unwrap();
    std::fs::copy(dir.path().join("A/pro_01.csv"), dir.path().join("A/pro_1.csv")).unwrap();
    let e = err(&spec);
    assert!(e.contains("imu_01.csv and imu_1.csv are both run 1"), "{e}");
}
