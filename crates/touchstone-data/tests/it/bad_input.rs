//! Small malformed (and small well-formed) files written by the tests themselves: every bad
//! input is a clear error naming the file/line/field, never a panic or a silent wrong answer.

use ndarray::{Array1, Array2, Array3};
use ndarray_npy::NpzWriter;
use std::path::{Path, PathBuf};
use touchstone_data::{Partition, Target, TaskKind};

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    if let Some(parent) = p.parent() {
        std::fs::create_dir_all(parent).unwrap();
    }
    std::fs::write(&p, text).unwrap();
    p
}

fn err(spec_str: &str) -> String {
    touchstone_data::load(spec_str).expect_err("should be rejected").to_string()
}

const TS_HEAD: &str = "@problemName t\n@univariate false\n@dimensions 2\n@equalLength true\n@classLabel true a b\n@data\n";

#[test]
fn ts_good_file_and_each_defect() {
    let dir = tempfile::tempdir().unwrap();
    let good = write(dir.path(), "g.ts", &format!("{TS_HEAD}1,2,3:4,5,6:a\n7,8,9:1,1,1:b\n"));
    let ds = touchstone_data::load(&format!("ts:{}", good.display())).unwrap();
    assert_eq!(ds.len(), 2);
    assert_eq!(ds.samples[0].signal.data, vec![1.0, 4.0, 2.0, 5.0, 3.0, 6.0], "dims become channels");
    assert_eq!(ds.samples[1].target, Target::Class(1));

    let cases = [
        ("missing.ts", format!("{TS_HEAD}1,?,3:4,5,6:a\n"), "missing value `?`"),
        ("nan.ts", format!("{TS_HEAD}1,NaN,3:4,5,6:a\n"), "missing value `NaN`"),
        ("text.ts", format!("{TS_HEAD}1,x,3:4,5,6:a\n"), "`x` is not a number"),
        ("ragged.ts", format!("{TS_HEAD}1,2,3:4,5:a\n"), "dimension 1 has 2 values"),
        ("dims.ts", format!("{TS_HEAD}1,2,3:a\n"), "1 dimensions, expected 2"),
        ("label.ts", format!("{TS_HEAD}1,2:3,4:c\n"), "label `c` is not among"),
        ("nodata.ts", "@problemName t\n@classLabel true a\n".to_string(), "no @data"),
        ("inf.ts", format!("{TS_HEAD}1,inf,3:4,5,6:a\n"), "non-finite"),
    ];
    for (name, text, want) in cases {
        let p = write(dir.path(), name, &text);
        let e = err(&format!("ts:{}", p.display()));
        assert!(e.contains(want), "{name}: {e}");
        assert!(e.contains(name), "{name}: error names the file: {e}");
    }
    // The line number of the bad case is reported.
    let p = write(dir.path(), "line.ts", &format!("{TS_HEAD}1,2:3,4:a\n1,2:3,oops:a\n"));
    assert!(err(&format!("ts:{}", p.display())).contains("line.ts:8:"));
}

#[test]
fn dataset_level_defects() {
    let dir = tempfile::tempdir().unwrap();
    let one = write(dir.path(), "one.ts", &format!("{TS_HEAD}1,2:3,4:a\n5,6:7,8:a\n"));
    let ds = touchstone_data::load(&format!("ts:{}", one.display())).unwrap();
    let e = ds.require_classification().unwrap_err().to_string();
    assert!(e.contains("only 1 class"), "{e}");
    let e = err(&format!("ts:{}?modalities=a:0-5", one.display()));
    assert!(e.contains("modality `a` names channel") && e.contains("2 channels"), "{e}");
    let e = err(&format!("ts:{}?modalities=a:0-1,b:1-1", one.display()));
    assert!(e.contains("both claim channel 1"), "{e}");
    let e = err(&format!("ts:{}?colour=red", one.display()));
    assert!(e.contains("unknown option `colour`"), "{e}");
    assert!(err("parquet:x").contains("unknown format"));
}

fn vulpi_tree(dir: &Path, imu_extra: &str) {
    let mut imu = String::from("time,wx,wy,wz,ax,ay,az\n");
    for i in 0..600 {
        imu += &format!("{},0.1,0.2,0.3,0.4,0.5,9.8\n", i as f32 * 0.02);
    }
    imu += imu_extra;
    let mut pro = String::from("time,velL,velR,curL,curR\n");
    for i in 0..200 {
        pro += &format!("{},{},1,2,3\n", i as f32 * 0.0625, i);
    }
    for class in ["A", "B"] {
        write(dir, &format!("{class}/imu_1.csv"), &imu);
        write(dir, &format!("{class}/pro_1.csv"), &pro);
    }
}

#[test]
fn vulpi_layout_and_defects() {
    let dir = tempfile::tempdir().unwrap();
    vulpi_tree(dir.path(), "");
    let ds = touchstone_data::load(&format!("vulpi:{}", dir.path().display())).unwrap();
    // 600 rows = 12 s: two full 5 s partitions (34 windows each) and a 2 s remainder
    // (100 rows: (100 - 85) / 5 + 1 = 4 windows).
    assert_eq!(ds.len(), 2 * (34 + 34 + 4));
    let w = touchstone_data::load(&format!("vulpi:{}?window=1.0&stride=0.5", dir.path().display())).unwrap();
    assert_eq!(w.max_len(), 50);

    let bad = tempfile::tempdir().unwrap();
    vulpi_tree(bad.path(), "12.0,0.1,0.2,x,0.4,0.5,9.8\n");
    let e = err(&format!("vulpi:{}", bad.path().display()));
    assert!(e.contains("imu_1.csv:602") && e.contains("`wz`"), "{e}");

    let bad = tempfile::tempdir().unwrap();
    vulpi_tree(bad.path(), "11.0,0.1,0.2,0.3,0.4,0.5,9.8\n");
    assert!(err(&format!("vulpi:{}", bad.path().display())).contains("must increase"));

    let bad = tempfile::tempdir().unwrap();
    vulpi_tree(bad.path(), "12.0,0.1,0.2\n");
    assert!(err(&format!("vulpi:{}", bad.path().display())).contains("3 fields, the header has 7"));

    let bad = tempfile::tempdir().unwrap();
    write(bad.path(), "A/imu_1.csv", "time,wx,wy,ax,ay,az\n0,1,2,3,4,5\n");
    write(bad.path(), "A/pro_1.csv", "time,velL,velR,curL,curR\n0,1,2,3,4\n");
    assert!(err(&format!("vulpi:{}", bad.path().display())).contains("missing column `wz`"));
}

fn icub_trial(steps: usize) -> String {
    let mut s = String::from("-10000\n");
    for t in 0..steps {
        s += &(0..9).map(|j| format!("{}", t * 10 + j)).collect::<Vec<_>>().join(" ");
        s += "\n11 12 13 14 15\n";
        for _ in 0..5 {
            s += &["250"; 12].join(" ");
            s += "\n";
        }
    }
    s
}

#[test]
fn icub_layout_and_defects() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "ball_1.txt", &icub_trial(3));
    write(dir.path(), "ball_2.txt", &icub_trial(5));
    write(dir.path(), "full_coke_1.txt", &icub_trial(2));
    let ds = touchstone_data::load(&format!("icub:{}", dir.path().display())).unwrap();
    assert_eq!(ds.len(), 2, "full_coke excluded");
    assert_eq!(ds.samples[0].signal.len(), 3);
    assert_eq!(ds.samples[0].signal.at(1, 0), 10.0, "encoder of step 2");
    assert_eq!(ds.samples[0].signal.at(0, 9), 250.0, "first taxel follows the 9 encoders (summary skipped)");

    let mut truncated = icub_trial(2);
    truncated.truncate(truncated.len() - 40);
    let truncated = truncated.rsplit_once('\n').unwrap().0.to_string();
    write(dir.path(), "ball_3.txt", &truncated);
    let e = err(&format!("icub:{}", dir.path().display()));
    assert!(e.contains("ball_3.txt") && e.contains("blocks of 7"), "{e}");
    std::fs::remove_file(dir.path().join("ball_3.txt")).unwrap();
    write(dir.path(), "ball_4.txt", &icub_trial(1).replace("11 12 13 14 15", "11 12 13 14"));
    let e = err(&format!("icub:{}", dir.path().display()));
    assert!(e.contains("ball_4.txt:3") && e.contains("4 values, expected 5"), "{e}");
}

#[test]
fn bigs2_defects() {
    let dir = tempfile::tempdir().unwrap();
    let mut header = String::from("object,slipped");
    for f in ["ff", "mf", "th"] {
        for k in 1..=24 {
            header += &format!(",{f}_biotac_{k}");
        }
    }
    let row = |obj: &str, s: &str, v: &str| format!("{obj},{s},{}\n", vec![v; 72].join(","));
    for palm in ["down", "side", "45"] {
        for sfx in ["", "_test"] {
            write(dir.path(), &format!("bts3v2_palm_{palm}{sfx}.csv"), &format!("{header}\n{}{}", row("cup", "0", "100"), row("can", "1", "200")));
        }
    }
    let ds = touchstone_data::load(&format!("bigs2:{}", dir.path().display())).unwrap();
    assert_eq!(ds.len(), 12);
    assert_eq!(ds.samples[0].signal.len(), 1);
    write(dir.path(), "bts3v2_palm_45_test.csv", &format!("{header}\n{}", row("can", "2", "200")));
    assert!(err(&format!("bigs2:{}", dir.path().display())).contains("expected 0 or 1"));
    write(dir.path(), "bts3v2_palm_45_test.csv", &format!("{header}\n{}", row("can", "1", "abc")));
    let e = err(&format!("bigs2:{}", dir.path().display()));
    assert!(e.contains("bts3v2_palm_45_test.csv:2") && e.contains("`abc` is not a number"), "{e}");
    std::fs::remove_file(dir.path().join("bts3v2_palm_45_test.csv")).unwrap();
    assert!(err(&format!("bigs2:{}", dir.path().display())).contains("missing BiGS V2 file"));
}

fn write_npz(path: &Path, x: &Array3<f32>, y: &Array1<i64>, extra: &[(&str, Array1<i64>)]) {
    let mut w = NpzWriter::new(std::fs::File::create(path).unwrap());
    w.add_array("x", x).unwrap();
    w.add_array("y", y).unwrap();
    for (k, v) in extra {
        w.add_array(*k, v).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn npz_with_manifest_groups_split_lengths() {
    let dir = tempfile::tempdir().unwrap();
    let x = Array3::from_shape_fn((4, 5, 3), |(i, t, c)| (i * 100 + t * 10 + c) as f32);
    let y = Array1::from(vec![0i64, 1, 0, 1]);
    let p = dir.path().join("d.npz");
    write_npz(
        &p,
        &x,
        &y,
        &[("groups", Array1::from(vec![7, 7, 8, 8])), ("split", Array1::from(vec![0, 0, 0, 1])), ("lengths", Array1::from(vec![5, 5, 3, 5]))],
    );
    write(dir.path(), "d.toml", "name = \"mine\"\nchannels = [\"Fx\", \"Fy\", \"Fz\"]\nclasses = [\"grass\", \"sand\"]\n[[modalities]]\nname = \"force\"\nchannels = [\"Fx\", 2]\n");
    let ds = touchstone_data::load(&format!("npz:{}", p.display())).unwrap();
    assert_eq!(ds.name, "mine");
    assert_eq!(ds.class_names, ["grass", "sand"]);
    assert_eq!(ds.modalities[0].channels, vec![0, 2]);
    assert_eq!(ds.samples[2].signal.len(), 3, "lengths trims padding");
    assert_eq!(ds.samples[1].signal.at(2, 1), 121.0);
    assert_eq!(ds.samples[0].group.as_deref(), Some("7"));
    assert_eq!(ds.samples[3].partition, Some(Partition::Test));

    // Regression targets from float y.
    let pr = dir.path().join("r.npz");
    let mut w = NpzWriter::new(std::fs::File::create(&pr).unwrap());
    w.add_array("x", &x).unwrap();
    w.add_array("y", &Array1::from(vec![300.5f32, 800.0, 1200.0, 420.0])).unwrap();
    w.finish().unwrap();
    let r = touchstone_data::load(&format!("npz:{}", pr.display())).unwrap();
    assert_eq!(r.task, TaskKind::Regression);
    assert_eq!(r.samples[0].target, Target::Real(300.5));

    // Multi-label indicators.
    let pm = dir.path().join("m.npz");
    let mut w = NpzWriter::new(std::fs::File::create(&pm).unwrap());
    w.add_array("x", &x).unwrap();
    w.add_array("y", &Array2::from_shape_vec((4, 3), vec![1u8, 0, 1, 0, 1, 0, 0, 0, 0, 1, 1, 1]).unwrap()).unwrap();
    w.finish().unwrap();
    let m = touchstone_data::load(&format!("npz:{}", pm.display())).unwrap();
    assert_eq!(m.task, TaskKind::MultiLabel);
    assert_eq!(m.samples[0].target, Target::MultiLabel(vec![0, 2]));
}

#[test]
fn npz_defects() {
    let dir = tempfile::tempdir().unwrap();
    let x = Array3::<f32>::zeros((3, 4, 2));
    let p = dir.path().join("short_y.npz");
    write_npz(&p, &x, &Array1::from(vec![0i64, 1]), &[]);
    assert!(err(&format!("npz:{}", p.display())).contains("`y` has 2 entries but `x` has 3"));

    let mut nan = x.clone();
    nan[[1, 2, 1]] = f32::NAN;
    let p = dir.path().join("nan.npz");
    write_npz(&p, &nan, &Array1::from(vec![0i64, 1, 0]), &[]);
    let e = err(&format!("npz:{}", p.display()));
    assert!(e.contains("sample 1") && e.contains("time step 2") && e.contains("ch_1"), "{e}");

    let p = dir.path().join("corrupt.npz");
    std::fs::write(&p, b"PK\x03\x04 definitely not a zip").unwrap();
    assert!(err(&format!("npz:{}", p.display())).contains("corrupt.npz"));

    let p = dir.path().join("noy.npz");
    let mut w = NpzWriter::new(std::fs::File::create(&p).unwrap());
    w.add_array("x", &x).unwrap();
    w.finish().unwrap();
    assert!(err(&format!("npz:{}", p.display())).contains("missing array `y`"));

    let p = dir.path().join("m.npz");
    write_npz(&p, &x, &Array1::from(vec![0i64, 1, 2]), &[]);
    write(dir.path(), "m.toml", "channels = [\"a\"]\n");
    assert!(err(&format!("npz:{}", p.display())).contains("lists 1 channels but `x` has 2"));
    write(dir.path(), "m.toml", "classes = [\"a\", \"b\"]\n");
    assert!(err(&format!("npz:{}", p.display())).contains("uses class index 2"));
    write(dir.path(), "m.toml", "colour = 3\n");
    assert!(err(&format!("npz:{}", p.display())).contains("m.toml"));
}

#[test]
fn qcat_layout() {
    let dir = tempfile::tempdir().unwrap();
    let force_cols = ["FL_x (N)", "FL_y (N)", "FL_z (N)", "FR_x (N)"];
    for (terrain, speed) in [(0, 1), (5, 2)] {
        let mut raw = format!("time (ms),a,b,eval_id,{}\n", force_cols.join(","));
        let mut imu = "time (ms),x,y,eval_id,ang_vel_x,lin_acc_z\n".to_string();
        for trial in 0..3 {
            for r in 0..(16 + trial) {
                let t = (trial * 1000 + r * 10) as f32;
                raw += &format!("{t},0,0,{trial},{},{},{},{}\n", terrain * 100 + r, 1, 2, 3);
                imu += &format!("{t},0,0,{trial},{},{}\n", r, 9.8);
            }
        }
        write(dir.path(), &format!("{terrain}_{speed}_legSensors_raw.csv"), &raw);
        write(dir.path(), &format!("{terrain}_{speed}_legSensors_imu.csv"), &imu);
    }
    let ds = touchstone_data::load(&format!("qcat:{}", dir.path().display())).unwrap();
    assert_eq!(ds.class_names, ["Concrete", "Sand"]);
    // 3 trials x 8 steps per file; shortest trial 16 rows → 2 rows per step.
    assert_eq!(ds.len(), 2 * 3 * 8);
    assert_eq!(ds.max_len(), 2);
    assert_eq!(ds.n_channels(), 6);
    assert_eq!(ds.modalities[1].name, "imu");
    assert_eq!(ds.samples[1].signal.at(0, 0), 2.0, "step 2 starts at row 2");
    assert_eq!(ds.samples[1].signal.at(0, 4), 2.0, "IMU aligned by time");
    let no_imu = touchstone_data::load(&format!("qcat:{}?imu=false", dir.path().display())).unwrap();
    assert_eq!(no_imu.n_channels(), 4);
    write(dir.path(), "0_1_legSensors_raw.csv", "time (ms),a,b,eval_id,FL_x (N)\n0,0,0,1,zz\n");
    let e = err(&format!("qcat:{}?steps=1&imu=false", dir.path().display()));
    assert!(e.contains("0_1_legSensors_raw.csv:2") && e.contains("`zz` is not a number"), "{e}");
}

/// A protocol-2 pickle of `{"train": [...], "test": [...]}` whose signals are numpy float32
/// arrays, written opcode by opcode the way numpy's `ndarray.__reduce__` emits them.
fn numpy_pickle(samples: &[(Vec<f32>, usize, usize, i64)], split: &[&str]) -> Vec<u8> {
    numpy_pickle_ordered(samples, split, "<")
}

/// [`numpy_pickle`] with the dtype's byte order (`<` or `>`) as numpy records it.
fn numpy_pickle_ordered(samples: &[(Vec<f32>, usize, usize, i64)], split: &[&str], order: &str) -> Vec<u8> {
    fn s(out: &mut Vec<u8>, v: &str) {
        out.push(b'X');
        out.extend((v.len() as u32).to_le_bytes());
        out.extend(v.as_bytes());
    }
    let mut o = vec![0x80, 2, b'}'];
    o.push(b'(');
    for (k, name) in split.iter().enumerate() {
        s(&mut o, name);
        o.extend([b']', b'(']);
        for (data, t, c, label) in samples.iter().filter(|x| x.3 as usize % split.len() == k || split.len() == 1) {
            o.extend([b'}', b'(']);
            s(&mut o, "signal");
            o.extend(b"cnumpy.core.multiarray\n_reconstruct\n");
            o.extend(b"cnumpy\nndarray\n");
            o.extend([b'K', 0, 0x85, b'C', 1, b'b', 0x87, b'R']);
            // state: (1, (t, c), dtype('f4'), False, raw)
            o.extend([b'(', b'K', 1, b'K', *t as u8, b'K', *c as u8, 0x86]);
            o.extend(b"cnumpy\ndtype\n");
            s(&mut o, "f4");
            o.extend([0x89, 0x88, 0x87, b'R', b'(', b'K', 3]);
            s(&mut o, order);
            o.extend([b'N', b'N', b'N', b'J']);
            o.extend((-1i32).to_le_bytes());
            o.push(b'J');
            o.extend((-1i32).to_le_bytes());
            o.extend([b'K', 0, b't', b'b', 0x89, b'B']);
            let raw: Vec<u8> = data.iter().flat_map(|v| v.to_le_bytes()).collect();
            o.extend((raw.len() as u32).to_le_bytes());
            o.extend(raw);
            o.extend([b't', b'b']);
            s(&mut o, "label");
            o.extend([b'K', *label as u8]);
            s(&mut o, "friction");
            o.push(b'G');
            o.extend(0.5f64.to_be_bytes());
            o.push(b'u');
        }
        o.push(b'e');
    }
    o.extend([b'u', b'.']);
    o
}

#[test]
fn putany_pickles_numpy_and_lists() {
    let dir = tempfile::tempdir().unwrap();
    let samples: Vec<(Vec<f32>, usize, usize, i64)> =
        (0..4).map(|i| ((0..160 * 6).map(|k| (k as f32) * 0.5 + i as f32).collect(), 160, 6, i as i64)).collect();
    let p = dir.path().join("putany.pickle");
    std::fs::write(&p, numpy_pickle(&samples, &["train", "test"])).unwrap();
    let ds = touchstone_data::load(&format!("putany:{}", p.display())).unwrap();
    assert_eq!(ds.len(), 4);
    assert_eq!(ds.max_len(), 160);
    assert_eq!(ds.partition_indices(Partition::Test).len(), 2);
    let s1 = ds.samples.iter().find(|s| s.target == Target::Class(2)).unwrap();
    assert_eq!(s1.signal.at(1, 3), (9.0 * 0.5) + 2.0, "row-major (T, C) float32 decoded");
    assert_eq!(ds.modalities[1].name, "torque");

    // Nested lists, as a pickle written by serde-pickle.
    use serde_pickle::{HashableValue as H, Value as V};
    let sig = V::List((0..3).map(|t| V::List((0..6).map(|c| V::F64((t * 6 + c) as f64)).collect())).collect());
    let item = V::Dict([(H::String("signal".into()), sig), (H::String("label".into()), V::I64(1))].into_iter().collect());
    let top = V::Dict([(H::String("train".into()), V::List(vec![item]))].into_iter().collect());
    let pl = dir.path().join("lists.pickle");
    std::fs::write(&pl, serde_pickle::value_to_vec(&top, Default::default()).unwrap()).unwrap();
    let ds = touchstone_data::load(&format!("putany:{}", pl.display())).unwrap();
    assert_eq!(ds.samples[0].signal.at(2, 5), 17.0);

    let bad: Vec<(Vec<f32>, usize, usize, i64)> = vec![(vec![0.0; 160 * 5], 160, 5, 0)];
    std::fs::write(&p, numpy_pickle(&bad, &["train"])).unwrap();
    assert!(err(&format!("putany:{}", p.display())).contains("5 channels, expected 6"));
    std::fs::write(&p, b"\x80\x02}q\x00(X\x05").unwrap();
    assert!(err(&format!("putany:{}", p.display())).contains("not a readable pickle"));
}

#[test]
fn putany_arrays_that_are_not_little_endian_finite_floats_are_named_as_such() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("putany.pickle");
    let spec = format!("putany:{}", p.display());
    let mut nan: Vec<f32> = (0..20 * 6).map(|k| k as f32 * 0.5 + 1.0).collect();
    nan[6 + 2] = f32::NAN;
    std::fs::write(&p, numpy_pickle(&[(nan, 20, 6, 0)], &["train"])).unwrap();
    let e = err(&spec);
    assert!(e.contains("train[0].signal") && e.contains("value at row 1, column 2 is NaN"), "{e}");
    // An int32 array's bytes read as float32: every value subnormal.
    let ints: Vec<f32> = (0..20 * 6).map(|k| f32::from_bits(k as u32)).collect();
    std::fs::write(&p, numpy_pickle(&[(ints, 20, 6, 0)], &["train"])).unwrap();
    assert!(err(&spec).contains("looks like an integer numpy array"));
    let fine: Vec<f32> = (0..20 * 6).map(|k| k as f32).collect();
    std::fs::write(&p, numpy_pickle_ordered(&[(fine, 20, 6, 0)], &["train"], ">")).unwrap();
    assert!(err(&spec).contains("a big-endian numpy array"));
}

#[test]
fn npz_directory_written_by_the_writer_round_trips_and_its_defects_are_named() {
    use touchstone_data::formats::npz::{self, Manifest, WriteTargets};
    let dir = tempfile::tempdir().unwrap();
    let x = Array3::from_shape_fn((4, 5, 2), |(i, t, c)| (i * 10 + t) as f32 + c as f32 * 0.5);
    let manifest = Manifest {
        name: Some("made".into()),
        task: Some(TaskKind::Regression),
        channels: Some(vec!["a".into(), "b".into()]),
        group_names: Some(vec!["box".into(), "ball".into()]),
        simulation: Some(toml::Value::try_from([("seed", 7)].into_iter().collect::<std::collections::BTreeMap<_, _>>()).unwrap()),
        ..Default::default()
    };
    let out = dir.path().join("ds");
    npz::write(&out, &x, WriteTargets::Reals(&[300.0, 400.0, 500.0, 600.0]), Some(&[0, 1, 1, 0]), &manifest).unwrap();
    // No temporary files are left behind.
    let mut names: Vec<String> = std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    assert_eq!(names, ["data.npz", "data.toml"]);
    let ds = touchstone_data::load(&format!("npz:{}", out.display())).unwrap();
    assert_eq!(ds.name, "made");
    assert_eq!(ds.task, TaskKind::Regression);
    assert_eq!(ds.samples[2].signal.at(3, 1), 23.5);
    assert_eq!(ds.samples[2].target, Target::Real(500.0));
    assert_eq!(ds.samples.iter().map(|s| s.group.clone().unwrap()).collect::<Vec<_>>(), ["box", "ball", "ball", "box"]);

    // A group id without a name, and a directory without data.npz, are named errors.
    npz::write(&out, &x, WriteTargets::Reals(&[1.0; 4]), Some(&[0, 1, 2, 0]), &manifest).unwrap();
    let e = err(&format!("npz:{}", out.display()));
    assert!(e.contains("groups[2]") && e.contains("group_names"), "{e}");
    let empty = dir.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let e = err(&format!("npz:{}", empty.display()));
    assert!(e.contains("data.npz"), "{e}");
    // Mismatched lengths are refused before anything is written.
    assert!(npz::write(&dir.path().join("bad"), &x, WriteTargets::Classes(&[0, 1]), None, &manifest).is_err());
    assert!(!dir.path().join("bad").join("data.npz").exists());
}

/// A 3-sample npz dataset whose image modality `cam` lists `files` (written by the caller).
fn image_dataset(dir: &Path, files: &[&str]) -> String {
    use touchstone_data::formats::npz::{self, Manifest, ManifestImages, WriteTargets};
    let x = Array3::<f32>::zeros((3, 4, 1));
    let manifest = Manifest {
        images: vec![ManifestImages { name: "cam".into(), files: files.iter().map(|s| s.to_string()).collect(), list: None }],
        ..Default::default()
    };
    npz::write(dir, &x, WriteTargets::Classes(&[0, 1, 0]), None, &manifest).unwrap();
    format!("npz:{}", dir.display())
}

#[test]
fn png_image_modalities_load_and_each_defect_is_named() {
    use touchstone_data::formats::image::write_png;
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // 3 × 2 RGB images: pixel (row 1, col 2) of image k is (k·100, 50, 255).
    for k in 0..3u8 {
        let mut px = vec![0u8; 2 * 3 * 3];
        px[(3 + 2) * 3..(3 + 2) * 3 + 3].copy_from_slice(&[k * 100, 50, 255]);
        write_png(&d.join(format!("img{k}.png")), 3, 2, 3, &px).unwrap();
    }
    let ds = touchstone_data::load(&image_dataset(d, &["img0.png", "img1.png", "img2.png"])).unwrap();
    assert_eq!(ds.streams.len(), 1);
    assert_eq!(ds.streams[0].channel_names, ["r", "g", "b"]);
    assert_eq!(ds.streams[0].image, Some(touchstone_data::ImageShape { height: 2, width: 3 }));
    let img = &ds.samples[2].streams[0];
    assert_eq!(img.len(), 6, "row-major pixels");
    assert_eq!(img.row(5), [200.0 / 255.0, 50.0 / 255.0, 1.0]);
    assert_eq!(img.row(0), [0.0, 0.0, 0.0]);

    // A missing file, a corrupt file, a size mismatch, a count mismatch: each names its cause.
    let sub = |name: &str| {
        let p = d.join(name);
        std::fs::create_dir_all(&p).unwrap();
        for k in 0..3 {
            std::fs::copy(d.join(format!("img{k}.png")), p.join(format!("img{k}.png"))).unwrap();
        }
        p
    };
    let missing = sub("missing");
    let e = err(&image_dataset(&missing, &["img0.png", "nope.png", "img2.png"]));
    assert!(e.contains("nope.png"), "{e}");
    let corrupt = sub("corrupt");
    std::fs::write(corrupt.join("img1.png"), b"\x89PNG\r\n\x1a\nthis is not a png").unwrap();
    let e = err(&image_dataset(&corrupt, &["img0.png", "img1.png", "img2.png"]));
    assert!(e.contains("img1.png") && e.contains("not a readable PNG"), "{e}");
    let sized = sub("sized");
    write_png(&sized.join("img2.png"), 4, 2, 3, &[0u8; 24]).unwrap();
    let e = err(&image_dataset(&sized, &["img0.png", "img1.png", "img2.png"]));
    assert!(e.contains("img2.png") && e.contains("must match"), "{e}");
    let e = err(&image_dataset(&sub("count"), &["img0.png", "img1.png"]));
    assert!(e.contains("lists 2 images") && e.contains("3 samples"), "{e}");
}
