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

// ---- Ragged ends (issue 30, item 1) ----

/// A copy of two shared Vulpi classes (CONCRETE runs 1–2 and DIRT_ROAD) in `dir`, with the wheel
/// file of CONCRETE run 1 ending `cut_1` s and DIRT_ROAD's `cut_2` s before its IMU log.
fn ragged_vulpi_copy(shared: &Path, dir: &Path, cut_1: f32, cut_2: f32) {
    let src = shared.join("vulpi_terrain");
    for (class, run, cut) in [("CONCRETE", 1, cut_1), ("CONCRETE", 2, 0.0), ("DIRT_ROAD", 1, cut_2)] {
        let imu = std::fs::read_to_string(src.join(format!("{class}/imu_{run}.csv"))).unwrap();
        let last: f32 = imu.lines().last().unwrap().split(',').next().unwrap().parse().unwrap();
        let pro = std::fs::read_to_string(src.join(format!("{class}/pro_{run}.csv"))).unwrap();
        let kept: Vec<&str> = pro
            .lines()
            .enumerate()
            .filter(|(i, l)| *i == 0 || l.split(',').next().unwrap().parse::<f32>().unwrap() <= last - cut)
            .map(|(_, l)| l)
            .collect();
        write(dir, &format!("{class}/imu_{run}.csv"), &imu);
        write(dir, &format!("{class}/pro_{run}.csv"), &(kept.join("\n") + "\n"));
    }
}

/// The windows of one run's group prefix, as (group, signal values).
fn run_windows(d: &touchstone_data::Dataset, prefix: &str) -> Vec<(String, Vec<f32>)> {
    d.samples
        .iter()
        .filter(|s| s.group.as_deref().is_some_and(|g| g.starts_with(prefix)))
        .map(|s| (s.group.clone().unwrap(), s.signal.data.clone()))
        .collect()
}

#[test]
fn runs_whose_wheel_log_ends_early_load_with_the_windows_of_the_common_span() {
    let Some(shared) = touchstone_data::shared::data_dir() else { return };
    let whole = tempfile::tempdir().unwrap();
    ragged_vulpi_copy(&shared, whole.path(), 0.0, 0.0);
    let ragged = tempfile::tempdir().unwrap();
    ragged_vulpi_copy(&shared, ragged.path(), 1.2, 3.0);
    let spec = |d: &Path, extra: &str| format!("vulpi:{}{extra}", d.display());
    let full = touchstone_data::load(&spec(whole.path(), "")).unwrap();
    let cut = touchstone_data::load(&spec(ragged.path(), "")).unwrap_or_else(|e| panic!("ragged ends must load: {e}"));
    // The untouched run keeps every window; a cut run keeps exactly the windows that end where
    // its wheel log still covers (within one wheel interval, 1/15 s): a prefix of the original's.
    assert_eq!(run_windows(&full, "CONCRETE/run2/"), run_windows(&cut, "CONCRETE/run2/"));
    let src = shared.join("vulpi_terrain");
    for (prefix, class, cut_s) in [("CONCRETE/run1/", "CONCRETE", 1.2f32), ("DIRT_ROAD/run1/", "DIRT_ROAD", 3.0)] {
        let (a, b) = (run_windows(&full, prefix), run_windows(&cut, prefix));
        let imu = std::fs::read_to_string(src.join(format!("{class}/imu_1.csv"))).unwrap();
        let t: Vec<f32> = imu.lines().skip(1).map(|l| l.split(',').next().unwrap().parse().unwrap()).collect();
        let pro = std::fs::read_to_string(ragged.path().join(format!("{class}/pro_1.csv"))).unwrap();
        let wheel_end: f32 = pro.lines().last().unwrap().split(',').next().unwrap().parse().unwrap();
        // The published protocol's windows (250-row pieces, 85-row windows every 5 rows) whose
        // last row lies inside the covered span.
        let covered = |end: f32| end <= wheel_end + 1.0 / 15.0 + 1e-3;
        let mut ends = Vec::new();
        for p0 in (0..t.len()).step_by(250) {
            let p1 = (p0 + 250).min(t.len());
            ends.extend((p0..).step_by(5).take_while(|s| s + 85 <= p1).map(|s| t[s + 84]));
        }
        assert_eq!(ends.len(), a.len(), "{prefix}: the protocol's windows of the whole run");
        assert!(wheel_end < t[t.len() - 1] - cut_s + 0.1, "{class}: the copy's wheel log is cut");
        assert_eq!(b.len(), ends.iter().filter(|&&e| covered(e)).count(), "{prefix}: windows of the common span");
        assert!(b.len() < a.len(), "{prefix}: the windows past the wheel log are dropped");
        for (i, ((ga, xa), (gb, xb))) in a.iter().zip(&b).enumerate() {
            assert_eq!(ga, gb, "{prefix}: window {i}");
            if ends[i] <= wheel_end {
                assert_eq!(xa, xb, "{prefix}: window {i} is the original one, unchanged");
            } else {
                // Within one wheel interval past its last row the wheel value is held, not
                // interpolated towards a row that is gone: the IMU channels are unchanged.
                let imu = |x: &[f32]| x.chunks(10).map(|r| r[..6].to_vec()).collect::<Vec<_>>();
                assert_eq!(imu(xa), imu(xb), "{prefix}: window {i}'s IMU rows");
            }
        }
    }
    // `span=strict` keeps today's rule: at most 1 s may be missing at either end.
    let e = touchstone_data::load(&spec(ragged.path(), "?span=strict")).expect_err("strict refuses 1.2 s").to_string();
    assert!(e.contains("pro_1.csv") && e.contains("do not span") && e.contains("imu_1.csv"), "{e}");
    let e = touchstone_data::load(&spec(ragged.path(), "?span=loose")).expect_err("unknown rule").to_string();
    assert!(e.contains("span=`loose`") && e.contains("common or strict"), "{e}");
}

#[test]
fn a_wheel_log_covering_less_than_half_of_its_run_names_both_files() {
    let dir = tempfile::tempdir().unwrap();
    // 12 s of IMU, wheel rows over its first 5 s only.
    vulpi_with_wheel(dir.path(), &(0..80).map(|i| (i as f32 * 0.0625, i as f32)).collect::<Vec<_>>());
    let e = err(&format!("vulpi:{}", dir.path().display()));
    assert!(e.contains("pro_1.csv") && e.contains("imu_1.csv") && e.contains("half"), "{e}");
    // Over 7 s of the 12 it loads, with the windows of those 7 s.
    let dir = tempfile::tempdir().unwrap();
    vulpi_with_wheel(dir.path(), &(0..113).map(|i| (i as f32 * 0.0625, i as f32)).collect::<Vec<_>>());
    let d = touchstone_data::load(&format!("vulpi:{}", dir.path().display())).unwrap();
    // 7.0 s + one wheel interval covered, 354 IMU rows: a 250-row piece (5 s) gives 34 windows,
    // the 104 rows left give 4.
    assert_eq!(d.len(), 2 * (34 + 4), "two classes of one run each");
}

// ---- Every read bounded and regular (issue 30, items 4 and 12) ----

#[test]
fn devices_fifos_and_folders_are_refused_before_they_are_read() {
    // `ts:/dev/zero` read 2.2 GB before anything stopped it; a FIFO blocked forever.
    let e = err("ts:/dev/zero");
    assert!(e.contains("/dev/zero") && e.contains("a device, not a regular file"), "{e}");
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("pipe.ts");
    assert!(std::process::Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let e = err(&format!("ts:{}", fifo.display()));
    assert!(e.contains("pipe.ts") && e.contains("FIFO"), "{e}");
    // A link to a device is judged by what it leads to.
    let link = dir.path().join("zero.ts");
    std::os::unix::fs::symlink("/dev/zero", &link).unwrap();
    assert!(err(&format!("ts:{}", link.display())).contains("a device"));
    // The same for CSV runs and an npz manifest.
    let runs = dir.path().join("runs");
    vulpi_with_wheel(&runs, &(0..200).map(|i| (i as f32 * 0.0625, i as f32)).collect::<Vec<_>>());
    std::fs::remove_file(runs.join("A/pro_1.csv")).unwrap();
    std::os::unix::fs::symlink("/dev/zero", runs.join("A/pro_1.csv")).unwrap();
    let e = err(&format!("vulpi:{}", runs.display()));
    assert!(e.contains("pro_1.csv") && e.contains("not a regular file"), "{e}");
}

#[test]
fn a_series_length_header_that_contradicts_the_data_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let head = "@problemName t\n@univariate true\n@equalLength true\n@seriesLength 4\n@classLabel true a b\n@data\n";
    let p = dir.path().join("t.ts");
    std::fs::write(&p, format!("{head}1,2,3,4:a\n1,2,3,4,5:b\n")).unwrap();
    let e = err(&format!("ts:{}", p.display()));
    assert!(e.contains("t.ts:8") && e.contains("@seriesLength 4") && e.contains("5 values"), "{e}");
    // Honest headers load; `@equalLength false` makes the length a maximum nobody checks.
    std::fs::write(&p, format!("{head}1,2,3,4:a\n5,6,7,8:b\n")).unwrap();
    assert_eq!(touchstone_data::load(&format!("ts:{}", p.display())).unwrap().len(), 2);
    std::fs::write(&p, format!("{}1,2,3:a\n5,6,7,8:b\n", head.replace("@equalLength true", "@equalLength false"))).unwrap();
    assert_eq!(touchstone_data::load(&format!("ts:{}", p.display())).unwrap().len(), 2);
}

#[test]
fn an_error_quotes_a_short_excerpt_of_a_long_value() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("long.ts");
    let junk = "x".repeat(100_000);
    std::fs::write(&p, format!("@problemName t\n@univariate true\n@classLabel true a b\n@data\n1,{junk},3:a\n")).unwrap();
    let e = err(&format!("ts:{}", p.display()));
    assert!(e.contains("long.ts:5") && e.contains("is not a number") && e.len() < 300, "{} characters", e.len());
}
