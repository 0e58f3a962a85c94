//! The mutation test (issue 18): a few hundred deterministic mutants of real recordings from
//! ../shared/data through every loader. Each must load into a valid, finite dataset or fail with
//! an error that names the file or folder — never panic, never hang. (The coverage-guided
//! counterpart is the cargo-fuzz suite in fuzz/; this one runs in CI.)

#[path = "mutate/inflating.rs"]
mod inflating;
#[path = "mutate/mod.rs"]
mod mutate;

use mutate::{guarded, Mutator};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;
use touchstone_data::{shared, Dataset};

/// A recording as files (relative path → bytes) and the spec that loads it from a folder.
struct Recording {
    format: &'static str,
    files: Vec<(String, Vec<u8>)>,
    spec: fn(&Path) -> String,
    mutants: usize,
}

fn head(path: &Path, lines: usize) -> Vec<u8> {
    let text = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut out = Vec::new();
    for l in text.split_inclusive(|&c| c == b'\n').take(lines) {
        out.extend_from_slice(l);
    }
    out
}

/// Header lines and every `step`-th case of a `.ts` file.
fn ts_cut(path: &Path, cases: usize, step: usize) -> Vec<u8> {
    let text = std::fs::read_to_string(path).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let at = lines.iter().position(|l| l.trim().eq_ignore_ascii_case("@data")).unwrap();
    let mut out: Vec<&str> = lines[..=at].to_vec();
    out.extend(lines[at + 1..].iter().step_by(step).take(cases));
    (out.join("\n") + "\n").into_bytes()
}

fn basic_motions(d: &Path) -> Dataset {
    touchstone_data::load(&format!("ts:{}/BasicMotions", d.display())).unwrap()
}

fn npz_recording(d: &Path) -> Vec<(String, Vec<u8>)> {
    use ndarray::{Array1, Array3};
    let ds = basic_motions(d);
    let picked: Vec<usize> = (0..ds.len()).step_by(ds.len() / 8).take(8).collect();
    let (t, c) = (40, ds.n_channels());
    let mut x = Array3::<f32>::zeros((picked.len(), t, c));
    for (n, &i) in picked.iter().enumerate() {
        for s in 0..t {
            for ch in 0..c {
                x[[n, s, ch]] = ds.samples[i].signal.data[s * c + ch];
            }
        }
    }
    let y = Array1::from_iter(picked.iter().map(|&i| ds.samples[i].target.class().unwrap() as i64));
    let groups = Array1::from_iter((0..picked.len()).map(|n| (n / 2) as i64));
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("data.npz");
    let mut w = ndarray_npy::NpzWriter::new(std::fs::File::create(&p).unwrap());
    w.add_array("x", &x).unwrap();
    w.add_array("y", &y).unwrap();
    w.add_array("groups", &groups).unwrap();
    w.finish().unwrap();
    let toml = format!(
        "name = \"basic-motions\"\ntask = \"classification\"\nchannels = [{}]\nclasses = [{}]\n[[modalities]]\nname = \"acc\"\nchannels = [0, 1, 2]\n[[modalities]]\nname = \"gyro\"\nchannels = [\"{}\", \"{}\", \"{}\"]\n",
        ds.channel_names.iter().map(|n| format!("\"{n}\"")).collect::<Vec<_>>().join(", "),
        ds.class_names.iter().map(|n| format!("\"{n}\"")).collect::<Vec<_>>().join(", "),
        ds.channel_names[3],
        ds.channel_names[4],
        ds.channel_names[5],
    );
    vec![("data.npz".into(), std::fs::read(&p).unwrap()), ("data.toml".into(), toml.into_bytes())]
}

/// BasicMotions' six channels as a PUTany pickle (its signals are (T, 6), like F/T sensors').
fn putany_recording(d: &Path) -> Vec<(String, Vec<u8>)> {
    use serde_pickle::{HashableValue as K, Value as V};
    let ds = basic_motions(d);
    let part = |from: usize| {
        V::List(
            (from..ds.len())
                .step_by(10)
                .take(4)
                .map(|i| {
                    let s = &ds.samples[i].signal;
                    let rows = (0..30).map(|t| V::List(s.data[t * 6..t * 6 + 6].iter().map(|&v| V::F64(v as f64)).collect())).collect();
                    let mut m = BTreeMap::new();
                    m.insert(K::String("signal".into()), V::List(rows));
                    m.insert(K::String("label".into()), V::I64(ds.samples[i].target.class().unwrap() as i64));
                    V::Dict(m)
                })
                .collect(),
        )
    };
    let mut top = BTreeMap::new();
    top.insert(K::String("train".into()), part(0));
    top.insert(K::String("val".into()), part(3));
    top.insert(K::String("test".into()), part(5));
    vec![("putany.pickle".into(), serde_pickle::value_to_vec(&V::Dict(top), Default::default()).unwrap())]
}

/// BasicMotions' values in the QCAT layout: 12 force columns (the six channels twice) and six
/// IMU columns, two trials per terrain file.
fn qcat_recording(d: &Path) -> Vec<(String, Vec<u8>)> {
    let ds = basic_motions(d);
    let force: Vec<String> = ["FL", "FR", "BL", "BR"].iter().flat_map(|l| ["x", "y", "z"].map(|a| format!("{l}_{a} (N)"))).collect();
    let imu_cols = ["ang_vel_x", "ang_vel_y", "ang_vel_z", "lin_acc_x", "lin_acc_y", "lin_acc_z"];
    let mut files = Vec::new();
    for terrain in 0..2 {
        let mut raw = format!("time (ms),a,b,eval_id,{}\n", force.join(","));
        let mut imu = format!("time (ms),a,b,eval_id,{}\n", imu_cols.join(","));
        for trial in 0..2 {
            let s = &ds.samples[terrain * 20 + trial].signal;
            for t in 0..24 {
                let v: Vec<String> = (0..12).map(|k| s.data[t * 6 + k % 6].to_string()).collect();
                raw += &format!("{},0,0,{trial},{}\n", trial * 10_000 + t * 10, v.join(","));
                if t % 2 == 0 {
                    let v: Vec<String> = (0..6).map(|k| s.data[t * 6 + k].to_string()).collect();
                    imu += &format!("{},0,0,{trial},{}\n", trial * 10_000 + t * 10, v.join(","));
                }
            }
        }
        files.push((format!("{terrain}_1_legSensors_raw.csv"), raw.into_bytes()));
        files.push((format!("{terrain}_1_legSensors_imu.csv"), imu.into_bytes()));
    }
    files
}

fn recordings(d: &Path) -> Vec<Recording> {
    let bm = d.join("BasicMotions/BasicMotions_TRAIN.ts");
    let vulpi = d.join("vulpi_terrain");
    let icub = d.join("icub_grasp/iCubGraspDataset");
    let bigs = d.join("bigs_v2");
    let mut bigs_files = Vec::new();
    for palm in ["down", "side", "45"] {
        bigs_files.push((format!("bts3v2_palm_{palm}.csv"), head(&bigs.join(format!("bts3v2_palm_{palm}.csv")), 40)));
        bigs_files.push((format!("bts3v2_palm_{palm}_test.csv"), head(&bigs.join(format!("bts3v2_palm_{palm}_test.csv")), 20)));
    }
    vec![
        Recording { format: "ts", files: vec![("x.ts".into(), ts_cut(&bm, 4, 10))], spec: |p| format!("ts:{}/x.ts", p.display()), mutants: 90 },
        Recording {
            format: "vulpi",
            files: ["CONCRETE", "DIRT_ROAD"]
                .iter()
                .flat_map(|c| {
                    [
                        (format!("{c}/imu_1.csv"), head(&vulpi.join(c).join("imu_1.csv"), 220)),
                        (format!("{c}/pro_1.csv"), head(&vulpi.join(c).join("pro_1.csv"), 75)),
                    ]
                })
                .collect(),
            spec: |p| format!("vulpi:{}?partition=2&window=1&stride=0.5", p.display()),
            mutants: 70,
        },
        Recording {
            format: "icub",
            files: vec![
                ("blue_bear_1.txt".into(), head(&icub.join("blue_bear_1.txt"), 1 + 7 * 8)),
                ("blue_bear_2.txt".into(), head(&icub.join("blue_bear_2.txt"), 1 + 7 * 8)),
            ]
            .into_iter()
            .chain(first_other_object(&icub))
            .collect(),
            spec: |p| format!("icub:{}", p.display()),
            mutants: 50,
        },
        Recording { format: "bigs2", files: bigs_files, spec: |p| format!("bigs2:{}", p.display()), mutants: 50 },
        Recording { format: "npz", files: npz_recording(d), spec: |p| format!("npz:{}/data.npz", p.display()), mutants: 70 },
        Recording { format: "putany", files: putany_recording(d), spec: |p| format!("putany:{}/putany.pickle", p.display()), mutants: 50 },
        Recording { format: "qcat", files: qcat_recording(d), spec: |p| format!("qcat:{}?steps=3", p.display()), mutants: 40 },
        Recording {
            format: "rosbag",
            files: ["DIRT_ROAD", "UNPLOUGHED"]
                .iter()
                .flat_map(|c| {
                    let bag = d.join("vulpi_bags").join(c).join("run_1");
                    [
                        (format!("{c}/run_1/metadata.yaml"), std::fs::read(bag.join("metadata.yaml")).unwrap()),
                        (format!("{c}/run_1/run_1.mcap"), std::fs::read(bag.join("run_1.mcap")).unwrap()),
                    ]
                })
                .collect(),
            spec: |p| format!("rosbag:{}?partition=2&window=1&stride=0.5", p.display()),
            mutants: 60,
        },
    ]
}

/// The first trial of an iCub object other than the blue bear, cut like the bear's.
fn first_other_object(icub: &Path) -> Option<(String, Vec<u8>)> {
    let mut names: Vec<PathBuf> = std::fs::read_dir(icub).unwrap().map(|e| e.unwrap().path()).collect();
    names.sort();
    let p = names.into_iter().find(|p| {
        let n = p.file_name().unwrap().to_string_lossy();
        n.ends_with("_1.txt") && !n.starts_with("blue_bear") && !n.starts_with("full_coke")
    })?;
    Some((p.file_name().unwrap().to_string_lossy().into_owned(), head(&p, 1 + 7 * 8)))
}

fn write_all(dir: &Path, files: &[(String, Vec<u8>)]) {
    for (rel, bytes) in files {
        let p = dir.join(rel);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, bytes).unwrap();
    }
}

/// Loads `spec` under the guard; an error must name `dir` (the file's folder), a dataset must be
/// finite.
fn check(what: &str, spec: String, dir: &Path) -> Result<usize, String> {
    let loaded = guarded(what, Duration::from_secs(60), move || touchstone_data::load(&spec).map_err(|e| e.to_string()));
    match loaded {
        Ok(ds) => {
            let finite = ds.samples.iter().all(|s| s.signal.data.iter().chain(s.streams.iter().flat_map(|x| &x.data)).all(|v| v.is_finite()));
            assert!(finite, "{what}: loaded with non-finite values");
            Ok(ds.len())
        }
        Err(msg) => {
            assert!(msg.contains(&dir.display().to_string()), "{what}: the error does not name the file or folder: {msg}");
            assert!(!msg.contains('\n'), "{what}: the error is not one line: {msg}");
            Err(msg)
        }
    }
}

#[test]
fn mutants_of_real_recordings_load_or_fail_naming_the_file() {
    let Some(d) = shared::data_dir() else { return };
    let mut tried = 0;
    for (ri, rec) in recordings(&d).into_iter().enumerate() {
        let base = tempfile::tempdir().unwrap();
        let whole = base.path().join("whole");
        write_all(&whole, &rec.files);
        let n = check(&format!("{} (unmutated)", rec.format), (rec.spec)(&whole), &whole)
            .unwrap_or_else(|e| panic!("{}: the unmutated recording fails: {e}", rec.format));
        assert!(n > 0);
        let mut m = Mutator::new(0x7e57 + ri as u64);
        let (mut loaded, mut refused) = (0, 0);
        for k in 0..rec.mutants {
            let dir = base.path().join(format!("m{k}"));
            let mut files = rec.files.clone();
            let i = m.below(files.len());
            let (how, bytes) = m.mutate(&files[i].1);
            files[i].1 = bytes;
            write_all(&dir, &files);
            let what = format!("{} mutant {k} ({}: {how})", rec.format, files[i].0);
            match check(&what, (rec.spec)(&dir), &dir) {
                Ok(_) => loaded += 1,
                Err(_) => refused += 1,
            }
            std::fs::remove_dir_all(&dir).unwrap();
            tried += 1;
        }
        println!("{}: {} mutants, {loaded} loaded, {refused} refused with an error naming the file", rec.format, rec.mutants);
        // The mutants must reach past the first check (else they test one error message).
        assert!(refused > 0 && loaded + refused == rec.mutants, "{}: {loaded} loaded, {refused} refused", rec.format);
    }
    assert!(tried >= 300, "{tried} mutants");
}

/// What a careless or hostile folder holds in place of one of a recording's files (issue 30):
/// a device, a FIFO, a folder, a link out of the recording.
#[derive(Debug, Clone, Copy)]
enum FileKind {
    LinkToDevZero,
    Fifo,
    Folder,
    LinkOutside,
}

fn replace_with(path: &Path, kind: FileKind, outside: &Path) {
    std::fs::remove_file(path).unwrap();
    match kind {
        FileKind::LinkToDevZero => std::os::unix::fs::symlink("/dev/zero", path).unwrap(),
        FileKind::Fifo => assert!(std::process::Command::new("mkfifo").arg(path).status().unwrap().success()),
        FileKind::Folder => std::fs::create_dir_all(path).unwrap(),
        FileKind::LinkOutside => std::os::unix::fs::symlink(outside, path).unwrap(),
    }
}

#[test]
fn files_that_are_devices_fifos_folders_or_links_out_are_refused_or_read_as_files() {
    let Some(d) = shared::data_dir() else { return };
    // A regular file of another format outside the recording: read as what it is (and refused by
    // the loader that expects another layout), never followed elsewhere.
    let outside = d.join("GunPoint/GunPoint_TRAIN.ts");
    let kinds = [FileKind::LinkToDevZero, FileKind::Fifo, FileKind::Folder, FileKind::LinkOutside];
    let (mut refused, mut loaded) = (0, 0);
    for rec in recordings(&d) {
        for (fi, (rel, _)) in rec.files.iter().enumerate() {
            for kind in kinds {
                let base = tempfile::tempdir().unwrap();
                let dir = base.path().join("r");
                write_all(&dir, &rec.files);
                replace_with(&dir.join(rel), kind, &outside);
                let what = format!("{} file {fi} ({rel}) as {kind:?}", rec.format);
                match check(&what, (rec.spec)(&dir), &dir) {
                    Ok(_) => {
                        // Only a link to a regular file may still load (e.g. an unused file).
                        assert!(matches!(kind, FileKind::LinkOutside), "{what}: loaded");
                        loaded += 1;
                    }
                    Err(_) => refused += 1,
                }
            }
        }
    }
    // rosbag: storage paths in metadata.yaml that leave the bag folder.
    let bags = recordings(&d).into_iter().find(|r| r.format == "rosbag").unwrap();
    let meta_rel = "DIRT_ROAD/run_1/metadata.yaml";
    let meta = String::from_utf8(bags.files.iter().find(|(r, _)| r == meta_rel).unwrap().1.clone()).unwrap();
    let other_bag = "../../UNPLOUGHED/run_1/run_1.mcap";
    for (k, path) in [other_bag.to_string(), "/etc/hostname".into(), "sub/../../x.mcap".into(), "./../run_1.mcap".into()].iter().enumerate() {
        let base = tempfile::tempdir().unwrap();
        let dir = base.path().join("r");
        write_all(&dir, &bags.files);
        std::fs::write(dir.join(meta_rel), meta.replace("  - run_1.mcap", &format!("  - run_1.mcap\n  - {path}"))).unwrap();
        let msg = check(&format!("rosbag storage path {k} ({path})"), (bags.spec)(&dir), &dir).expect_err("refused");
        assert!(msg.contains("out of the bag folder"), "{path}: {msg}");
        refused += 1;
    }
    println!("file kinds: {} cases, {loaded} loaded (links to a regular file), {refused} refused", loaded + refused);
    assert!(refused >= 4 * 15);
}

#[test]
fn an_npz_member_that_inflates_past_the_input_limit_is_refused_before_decompressing() {
    // The inflating-member mutant (issue 30): 4.5 GiB of zeros that deflate to ~4.5 MB, declared
    // honestly in the archive and the .npy header, so only the bound stops the allocation.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("data.npz");
    inflating::write_inflating_npz(&p, 9 << 29);
    let spec = format!("npz:{}", p.display());
    let msg = guarded("an inflating npz", Duration::from_secs(60), move || touchstone_data::load(&spec).map(|d| d.len()).map_err(|e| e.to_string()))
        .expect_err("refused");
    assert!(msg.contains("data.npz") && msg.contains("inflate"), "{msg}");
}
