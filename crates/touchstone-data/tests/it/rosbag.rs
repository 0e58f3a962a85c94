//! The `rosbag` loader (issue 19) on the real bags in ../shared/data: the same windows as the
//! `vulpi` loader cuts from the CSV runs the bags were written from, MCAP and sqlite3 alike, and a
//! one-line error naming the file for each kind of bad bag.

use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;
use touchstone_data::{shared, Dataset};

fn load(spec: &str) -> Dataset {
    touchstone_data::load(spec).unwrap_or_else(|e| panic!("{spec}: {e}"))
}

fn err(spec: &str) -> String {
    touchstone_data::load(spec).expect_err("should be refused").to_string()
}

/// Two datasets hold the same windows: classes, groups, lengths, and values to float precision
/// (the CSV's decimal text is read to f32 directly, the bag's through f64).
fn assert_same_windows(a: &Dataset, b: &Dataset, what: &str) {
    assert_eq!(a.class_names, b.class_names, "{what}: classes");
    assert_eq!(a.len(), b.len(), "{what}: windows");
    assert_eq!(a.n_channels(), b.n_channels(), "{what}: channels");
    assert_eq!(
        a.modalities.iter().map(|m| m.channels.clone()).collect::<Vec<_>>(),
        b.modalities.iter().map(|m| m.channels.clone()).collect::<Vec<_>>()
    );
    assert_eq!(a.streams.len(), b.streams.len(), "{what}: streams");
    for (i, (x, y)) in a.samples.iter().zip(&b.samples).enumerate() {
        assert_eq!(x.target, y.target, "{what}: window {i}");
        assert_eq!(x.group, y.group, "{what}: window {i}");
        let signals = std::iter::once((&x.signal, &y.signal)).chain(x.streams.iter().zip(&y.streams));
        for (s, t) in signals {
            assert_eq!((s.len(), s.channels), (t.len(), t.channels), "{what}: window {i} ({:?})", x.group);
            for (u, v) in s.data.iter().zip(&t.data) {
                assert!((u - v).abs() <= 1e-6 * u.abs().max(1.0), "{what}: window {i} ({:?}): {u} vs {v}", x.group);
            }
        }
    }
}

#[test]
fn vulpi_bags_cut_the_windows_the_csv_runs_do_at_either_rate() {
    let Some(d) = shared::data_dir() else { return };
    for rates in ["resampled", "native"] {
        let csv = load(&format!("vulpi:{}?rates={rates}", d.join("vulpi_terrain").display()));
        let bags = load(&format!("rosbag:{}?rates={rates}", d.join("vulpi_bags").display()));
        assert!(csv.len() > 1000);
        assert_same_windows(&csv, &bags, rates);
        assert_eq!(bags.modalities[0].name, "imu_data");
        assert_eq!(bags.channel_names[0], "imu_data.angular_velocity.x");
        let wheel = if rates == "native" { bags.streams[0].channel_names.clone() } else { bags.channel_names[6..].to_vec() };
        let want: Vec<String> = ["left_wheel.velocity", "right_wheel.velocity", "left_wheel.effort", "right_wheel.effort"]
            .iter()
            .map(|c| format!("wheels_joint_states.{c}"))
            .collect();
        assert_eq!(wheel, want, "velocity = velL, velR; effort = curL, curR, as the CSV columns");
    }
}

#[test]
fn sqlite3_bags_give_the_windows_of_their_mcap_twins() {
    let Some(d) = shared::data_dir() else { return };
    let db3 = load(&format!("rosbag:{}", d.join("vulpi_bags_sqlite3").display()));
    let mcap = load(&format!("rosbag:{}", d.join("vulpi_bags").display()));
    let twins: Vec<usize> = (0..mcap.len())
        .filter(|&i| mcap.samples[i].group.as_deref().is_some_and(|g| g.starts_with("CONCRETE/run1/") || g.starts_with("DIRT_ROAD/run1/")))
        .collect();
    let mut mcap = mcap.subset(&twins);
    mcap.class_names.truncate(2);
    assert!(db3.len() > 100);
    assert_same_windows(&db3, &mcap, "sqlite3 vs MCAP");
    // Receive times equal the header stamps in these bags.
    assert_same_windows(&load(&format!("rosbag:{}?clock=receive", d.join("vulpi_bags_sqlite3").display())), &db3, "clock=receive");
}

// ---- bags written here, with Foxglove's MCAP writer and the cdr crate ----

#[derive(Serialize)]
struct Time {
    sec: i32,
    nanosec: u32,
}

#[derive(Serialize)]
struct Header {
    stamp: Time,
    frame_id: String,
}

#[derive(Serialize)]
struct Vector3 {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Serialize)]
struct Wrench {
    force: Vector3,
    torque: Vector3,
}

#[derive(Serialize)]
struct WrenchStamped {
    header: Header,
    wrench: Wrench,
}

fn wrench(t_ns: i64, k: f64) -> Vec<u8> {
    let m = WrenchStamped {
        header: Header { stamp: Time { sec: (t_ns / 1_000_000_000) as i32, nanosec: (t_ns % 1_000_000_000) as u32 }, frame_id: "foot".into() },
        wrench: Wrench { force: Vector3 { x: k, y: 2.0 * k, z: 9.8 }, torque: Vector3 { x: 0.1, y: -k, z: 0.0 } },
    };
    cdr::serialize::<_, _, cdr::CdrLe>(&m, cdr::Infinite).unwrap()
}

/// An MCAP bag at `path` with one topic of `type_name` and the given (stamp, CDR bytes) messages.
fn write_mcap(path: &Path, topic: &str, type_name: &str, messages: &[(i64, Vec<u8>)]) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(path).unwrap())).unwrap();
    let schema = w.add_schema(type_name, "ros2msg", b"").unwrap();
    let channel = w.add_channel(schema, topic, "cdr", &BTreeMap::new()).unwrap();
    for (i, (t, data)) in messages.iter().enumerate() {
        let header = mcap::records::MessageHeader { channel_id: channel, sequence: i as u32, log_time: *t as u64, publish_time: *t as u64 };
        w.write_to_known_channel(&header, data).unwrap();
    }
    w.finish().unwrap();
}

#[derive(Serialize)]
struct Text {
    data: String,
}

/// An MCAP bag with a wrench topic and a `std_msgs/msg/String` label topic.
fn write_labelled_mcap(path: &Path, wrenches: &[(i64, Vec<u8>)], labels: &[(i64, &str)]) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(path).unwrap())).unwrap();
    let ws = w.add_schema("geometry_msgs/msg/WrenchStamped", "ros2msg", b"").unwrap();
    let wc = w.add_channel(ws, "/foot/wrench", "cdr", &BTreeMap::new()).unwrap();
    let ls = w.add_schema("std_msgs/msg/String", "ros2msg", b"").unwrap();
    let lc = w.add_channel(ls, "/terrain", "cdr", &BTreeMap::new()).unwrap();
    let mut all: Vec<(i64, u16, Vec<u8>)> = wrenches.iter().map(|(t, d)| (*t, wc, d.clone())).collect();
    all.extend(labels.iter().map(|(t, l)| (*t, lc, cdr::serialize::<_, _, cdr::CdrLe>(&Text { data: l.to_string() }, cdr::Infinite).unwrap())));
    all.sort_by_key(|m| m.0);
    for (i, (t, ch, data)) in all.iter().enumerate() {
        let header = mcap::records::MessageHeader { channel_id: *ch, sequence: i as u32, log_time: *t as u64, publish_time: *t as u64 };
        w.write_to_known_channel(&header, data).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn labels_from_a_file_of_intervals_or_a_label_topic_drop_windows_that_straddle_two() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("bags/run_1.mcap");
    let t0 = 1_700_000_000_000_000_000;
    write_labelled_mcap(&bag, &foot_run(t0, 1.0), &[(t0, "grass"), (t0 + 5_000_000_000, "sand")]);
    let labels = dir.path().join("labels.csv");
    std::fs::write(&labels, "bag,start_s,end_s,label\nrun_1,0,5,grass\nrun_1,5,10,sand\n").unwrap();
    let q = "window=1&stride=0.5&partition=10";
    let by_file = load(&format!("rosbag:{}?{q}&labels={}", dir.path().join("bags").display(), labels.display()));
    let by_topic = load(&format!("rosbag:{}?{q}&label_topic=/terrain", bag.display()));
    for ds in [&by_file, &by_topic] {
        assert_eq!(ds.class_names, ["grass", "sand"]);
        // Windows start every 0.5 s from 0 to 9 s; the one from 4.5 s spans both labels.
        assert_eq!(ds.class_counts(), vec![9, 9]);
        assert_eq!(ds.channel_names.len(), 6, "the label topic is not a signal");
    }
    std::fs::write(&labels, "bag,start_s,end_s,label\nrun_2,0,5,grass\n").unwrap();
    let e = err(&format!("rosbag:{}?{q}&labels={}", dir.path().join("bags").display(), labels.display()));
    assert!(e.contains("labels.csv:2") && e.contains("bag `run_2` is not among the bags loaded (run_1)"), "{e}");
    let e = err(&format!("rosbag:{}?{q}&label_topic=/foot/wrench", bag.display()));
    assert!(e.contains("run_1.mcap") && e.contains("expected std_msgs/msg/String"), "{e}");
}

/// A foot force/torque run: 10 s at 100 Hz, stamps from `t0`.
fn foot_run(t0: i64, k: f64) -> Vec<(i64, Vec<u8>)> {
    (0..1000).map(|i| (t0 + i * 10_000_000, wrench(t0 + i * 10_000_000, k + (i % 7) as f64 * 0.1))).collect()
}

#[test]
fn wrench_bags_load_as_force_torque_windows() {
    let dir = tempfile::tempdir().unwrap();
    for (class, k) in [("grass", 1.0), ("sand", 3.0)] {
        for run in 1..=2 {
            write_mcap(
                &dir.path().join(format!("{class}/run_{run}.mcap")),
                "/foot/wrench",
                "geometry_msgs/msg/WrenchStamped",
                &foot_run(1_700_000_000_000_000_000 + run * 3_600_000_000_000, k),
            );
        }
    }
    let ds = load(&format!("rosbag:{}?window=1&stride=0.5&partition=5&names=/foot/wrench:foot", dir.path().display()));
    assert_eq!(ds.class_names, ["grass", "sand"]);
    assert_eq!(ds.channel_names, ["foot.force.x", "foot.force.y", "foot.force.z", "foot.torque.x", "foot.torque.y", "foot.torque.z"]);
    // 10 s = two 5 s pieces of 500 steps, each 9 windows of 100 steps every 50.
    assert_eq!(ds.len(), 2 * 2 * 2 * 9);
    assert_eq!(ds.samples[0].group.as_deref(), Some("grass/run1/part0"));
    assert_eq!(ds.samples[0].signal.at(0, 2), 9.8);
    assert_eq!(ds.samples[0].signal.at(0, 1), 2.0);
}

#[test]
fn bad_bags_get_one_line_naming_the_file_and_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let good = root.join("good/a/run_1.mcap");
    write_mcap(&good, "/foot/wrench", "geometry_msgs/msg/WrenchStamped", &foot_run(0, 1.0));
    write_mcap(&root.join("good/b/run_1.mcap"), "/foot/wrench", "geometry_msgs/msg/WrenchStamped", &foot_run(0, 2.0));
    let spec = |sub: &str, q: &str| format!("rosbag:{}{q}", root.join(sub).display());
    assert_eq!(load(&spec("good", "")).n_classes(), 2);
    let copy_good = |sub: &str| {
        for class in ["a", "b"] {
            std::fs::create_dir_all(root.join(sub).join(class)).unwrap();
            std::fs::copy(root.join(format!("good/{class}/run_1.mcap")), root.join(format!("{sub}/{class}/run_1.mcap"))).unwrap();
        }
    };

    let cases: Vec<(&str, Box<dyn Fn() -> String>, &str, &str)> = vec![
        (
            "missing topic",
            Box::new(|| err(&spec("good", "?topics=/imu/data"))),
            "run_1.mcap",
            "no topic `/imu/data` (the bag has: /foot/wrench (geometry_msgs/msg/WrenchStamped))",
        ),
        (
            "truncated",
            Box::new(|| {
                copy_good("truncated");
                let p = root.join("truncated/a/run_1.mcap");
                let bytes = std::fs::read(&p).unwrap();
                std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
                err(&spec("truncated", ""))
            }),
            "truncated/a/run_1.mcap",
            "not a readable MCAP file",
        ),
        (
            "unsupported type",
            Box::new(|| {
                copy_good("strings");
                write_mcap(
                    &root.join("strings/a/run_1.mcap"),
                    "/chatter",
                    "std_msgs/msg/String",
                    &[(0, vec![0, 1, 0, 0, 3, 0, 0, 0, b'h', b'i', 0])],
                );
                err(&spec("strings", "?topics=/chatter"))
            }),
            "strings/a/run_1.mcap",
            "topic `/chatter` has type `std_msgs/msg/String`, which this reader has no struct for",
        ),
        (
            "stamps out of order",
            Box::new(|| {
                copy_good("order");
                let mut msgs = foot_run(0, 1.0);
                msgs.swap(10, 11);
                write_mcap(&root.join("order/a/run_1.mcap"), "/foot/wrench", "geometry_msgs/msg/WrenchStamped", &msgs);
                err(&spec("order", ""))
            }),
            "order/a/run_1.mcap",
            "topic `/foot/wrench`, message 11: header stamp 100000000 ns does not increase (after 110000000 ns)",
        ),
        (
            "empty",
            Box::new(|| {
                copy_good("empty");
                write_mcap(&root.join("empty/a/run_1.mcap"), "/foot/wrench", "geometry_msgs/msg/WrenchStamped", &[]);
                err(&spec("empty", ""))
            }),
            "empty/a/run_1.mcap",
            "the bag holds no messages",
        ),
        (
            "corrupt db3",
            Box::new(|| {
                copy_good("db3");
                std::fs::remove_file(root.join("db3/a/run_1.mcap")).unwrap();
                std::fs::write(root.join("db3/a/run_1.db3"), b"SQLite format 3\0 but then nothing a database holds").unwrap();
                err(&spec("db3", ""))
            }),
            "db3/a/run_1.db3",
            "not a readable rosbag2 sqlite3 file",
        ),
        (
            "metadata naming absent files",
            Box::new(|| {
                copy_good("meta");
                let bag = root.join("meta/a/run_1");
                std::fs::create_dir_all(&bag).unwrap();
                std::fs::rename(root.join("meta/a/run_1.mcap"), bag.join("run_1_0.mcap")).unwrap();
                let yaml = "rosbag2_bagfile_information:\n  version: 8\n  storage_identifier: mcap\n  relative_file_paths:\n  - run_1_0.mcap\n  - run_1_1.mcap\n";
                std::fs::write(bag.join("metadata.yaml"), yaml).unwrap();
                err(&spec("meta", ""))
            }),
            "meta/a/run_1/metadata.yaml",
            "names storage file `run_1_1.mcap`, which is not there",
        ),
        ("a single bag", Box::new(|| err(&format!("rosbag:{}", good.display()))), "run_1.mcap", "a single bag has no class: name its labels"),
    ];
    for (what, run, file, msg) in cases {
        let e = run();
        assert!(e.contains(file) && e.contains(msg), "{what}: {e}");
        assert!(!e.contains('\n'), "{what}: not one line: {e}");
    }
}

#[test]
fn an_mcap_record_longer_than_its_chunk_is_an_error_not_a_panic() {
    // Record lengths inside an uncompressed chunk that overrun it. (The fuzz suite's finding —
    // `mcap` 0.26 panicking in its linear reader on a damaged chunk of a real bag — is a mutant
    // of ../shared data, so it is not kept here; `read_mcap` now turns any panic of that crate
    // into this one-line error.)
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("a/run_1.mcap");
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    {
        let opts = mcap::WriteOptions::new().compression(None);
        let mut w = opts.create(std::io::BufWriter::new(std::fs::File::create(&p).unwrap())).unwrap();
        let schema = w.add_schema("geometry_msgs/msg/WrenchStamped", "ros2msg", b"").unwrap();
        let ch = w.add_channel(schema, "/foot/wrench", "cdr", &BTreeMap::new()).unwrap();
        for (i, (t, data)) in foot_run(0, 1.0).iter().take(50).enumerate() {
            w.write_to_known_channel(
                &mcap::records::MessageHeader { channel_id: ch, sequence: i as u32, log_time: *t as u64, publish_time: *t as u64 },
                data,
            )
            .unwrap();
        }
        w.finish().unwrap();
    }
    let good = std::fs::read(&p).unwrap();
    let record_len = (22 + wrench(0, 1.0).len()) as u64;
    let mut tried = 0;
    for at in (0..good.len() - 9).filter(|&i| good[i] == 0x05 && u64::from_le_bytes(good[i + 1..i + 9].try_into().unwrap()) == record_len).take(3) {
        for extra in [1u64, 7, 1000] {
            let mut bad = good.clone();
            bad[at + 1..at + 9].copy_from_slice(&(record_len + extra).to_le_bytes());
            std::fs::write(&p, &bad).unwrap();
            let spec = format!("rosbag:{}", dir.path().display());
            let e = std::panic::catch_unwind(|| touchstone_data::load(&spec).map(|_| ()).map_err(|e| e.to_string())).expect("no panic");
            if let Err(e) = e {
                assert!(e.contains("run_1.mcap"), "{e}");
            }
            tried += 1;
        }
    }
    assert!(tried > 0, "found the message records to damage");
}

/// An MCAP file of one zstd chunk holding `records`, with `declared` as the chunk's stated
/// uncompressed size; the zstd frame is one raw block, written by hand.
fn mcap_with_zstd_chunk(records: &[u8], declared: u64) -> Vec<u8> {
    let string = |s: &str| [&(s.len() as u32).to_le_bytes()[..], s.as_bytes()].concat();
    let record = |op: u8, body: &[u8]| [&[op][..], &(body.len() as u64).to_le_bytes(), body].concat();
    assert!(records.len() < 256);
    let zstd = [&[0x28, 0xB5, 0x2F, 0xFD, 0x20, records.len() as u8][..], &((records.len() as u32) << 3 | 1).to_le_bytes()[..3], records].concat();
    let chunk = [
        &0u64.to_le_bytes()[..],
        &0u64.to_le_bytes(),
        &declared.to_le_bytes(),
        &0u32.to_le_bytes(),
        &string("zstd"),
        &(zstd.len() as u64).to_le_bytes(),
        &zstd,
    ]
    .concat();
    [&b"\x89MCAP0\r\n"[..], &record(0x01, &[string("ros2"), string("t")].concat()), &record(0x06, &chunk)].concat()
}

#[test]
fn a_compressed_chunk_that_declares_a_huge_record_or_size_is_refused_before_any_allocation() {
    // The fuzz suite's second `mcap` 0.26 finding: inside a compressed chunk the crate sizes its
    // buffer from a record's declared length (here 2^50 bytes, which would abort the process
    // with an allocation failure; 2^63 panicked with "capacity overflow"). `read_mcap` now caps
    // declared lengths (`MAX_MCAP_RECORD`), so both are one-line errors naming the file.
    let huge_message = [&[0x05][..], &(1u64 << 50).to_le_bytes(), &[0u8; 16]].concat();
    let ok = [&[0x05][..], &16u64.to_le_bytes(), &[0u8; 16]].concat();
    for (what, bytes) in [
        ("a record of 2^50 bytes", mcap_with_zstd_chunk(&huge_message, huge_message.len() as u64)),
        ("a record of 2^63 bytes", mcap_with_zstd_chunk(&[&[0x05][..], &(1u64 << 63).to_le_bytes(), &[0u8; 16]].concat(), 25)),
        ("a chunk of 2^50 bytes", mcap_with_zstd_chunk(&ok, 1 << 50)),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a/run_1.mcap");
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(&p, &bytes).unwrap();
        let e = err(&format!("rosbag:{}", dir.path().display()));
        assert!(e.contains("run_1.mcap") && e.contains("not a readable MCAP file"), "{what}: {e}");
        if what.starts_with("a record") {
            assert!(e.contains("exceeds limit"), "{what}: names the size: {e}");
        }
        assert!(!e.contains('\n'), "{what}: {e}");
    }
}

/// This process's peak resident memory (Linux `VmHWM`), in MiB.
fn peak_rss_mib() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let kb: u64 = status.lines().find_map(|l| l.strip_prefix("VmHWM:")).unwrap().trim().trim_end_matches("kB").trim().parse().unwrap();
    kb / 1024
}

#[test]
fn a_string_length_of_four_gib_in_a_message_is_an_error_without_the_allocation() {
    // The fuzz suite's `cdr` 0.2.4 finding: a JointState whose first joint name declares
    // 0xFFFFFFF0 bytes made the decoder allocate (and zero) 4 GiB before noticing the message
    // is 40 bytes long. Strings are now read as checked byte sequences.
    let mut js = vec![0u8, 1, 0, 0]; // CDR little-endian encapsulation
    js.extend(1i32.to_le_bytes()); // header.stamp.sec
    js.extend(0u32.to_le_bytes()); // header.stamp.nanosec
    js.extend(2u32.to_le_bytes()); // header.frame_id: "a\0"
    js.extend(b"a\0\0\0"); // (padded to 4)
    js.extend(1u32.to_le_bytes()); // name: one string
    js.extend(0xFFFF_FFF0u32.to_le_bytes()); // of 4 GiB
    js.extend(b"left_wheel\0");
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("a/run_1.mcap");
    write_mcap(&p, "/wheels/joint_states", "sensor_msgs/msg/JointState", &[(1_000_000_000, js.clone()), (2_000_000_000, js)]);
    let before = peak_rss_mib();
    let e = err(&format!("rosbag:{}", dir.path().display()));
    let grew = peak_rss_mib().saturating_sub(before);
    assert!(e.contains("run_1.mcap") && e.contains("not a valid CDR message"), "{e}");
    assert!(grew < 1024, "reading a 40-byte message raised the peak memory by {grew} MiB");
}

/// A copy of the MCAP in `src` at `dst` without the messages of `topic` logged after `until_ns`.
fn copy_mcap_without_tail(src: &Path, dst: &Path, topic: &str, until_ns: u64) {
    let bytes = std::fs::read(src).unwrap();
    std::fs::create_dir_all(dst.parent().unwrap()).unwrap();
    let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(dst).unwrap())).unwrap();
    let mut channels: BTreeMap<u16, u16> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == topic && m.log_time > until_ns {
            continue;
        }
        let ch = match channels.get(&m.channel.id) {
            Some(&c) => c,
            None => {
                let s = m.channel.schema.as_ref().unwrap();
                let schema = w.add_schema(&s.name, &s.encoding, &s.data).unwrap();
                let c = w.add_channel(schema, &m.channel.topic, &m.channel.message_encoding, &BTreeMap::new()).unwrap();
                channels.insert(m.channel.id, c);
                c
            }
        };
        let header = mcap::records::MessageHeader { channel_id: ch, sequence: m.sequence, log_time: m.log_time, publish_time: m.publish_time };
        w.write_to_known_channel(&header, &m.data).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn a_bag_whose_wheel_topic_ends_early_gives_the_windows_of_its_cut_csv_twin() {
    // Issue 30, item 1 for bags: CONCRETE run 1 with its wheel log 1.2 s short, as a bag and as
    // CSV files cut at the same instant, load to the same windows (those of the common span).
    let Some(d) = shared::data_dir() else { return };
    let dir = tempfile::tempdir().unwrap();
    let (bags, csv) = (dir.path().join("bags"), dir.path().join("csv"));
    let imu = std::fs::read_to_string(d.join("vulpi_terrain/CONCRETE/imu_1.csv")).unwrap();
    let last: f64 = imu.lines().last().unwrap().split(',').next().unwrap().parse().unwrap();
    let cut_s = last - 1.2;
    let pro = std::fs::read_to_string(d.join("vulpi_terrain/CONCRETE/pro_1.csv")).unwrap();
    let kept: Vec<&str> =
        pro.lines().enumerate().filter(|(i, l)| *i == 0 || l.split(',').next().unwrap().parse::<f64>().unwrap() <= cut_s).map(|(_, l)| l).collect();
    std::fs::create_dir_all(csv.join("CONCRETE")).unwrap();
    std::fs::write(csv.join("CONCRETE/imu_1.csv"), &imu).unwrap();
    std::fs::write(csv.join("CONCRETE/pro_1.csv"), kept.join("\n") + "\n").unwrap();
    // The bags' clock starts at 1623000000 s (metadata.yaml's starting time), their stamps equal
    // the CSV times from there.
    let t0_ns = 1_623_000_000_000_000_000u64;
    copy_mcap_without_tail(
        &d.join("vulpi_bags/CONCRETE/run_1/run_1.mcap"),
        &bags.join("CONCRETE/run_1.mcap"),
        "/wheels/joint_states",
        t0_ns + (cut_s * 1e9).round() as u64 + 1_000_000,
    );
    let from_csv = load(&format!("vulpi:{}", csv.display()));
    let from_bag = load(&format!("rosbag:{}", bags.display()));
    let whole = load(&format!("vulpi:{}", d.join("vulpi_terrain").display()));
    let whole_run: usize = whole.samples.iter().filter(|s| s.group.as_deref().is_some_and(|g| g.starts_with("CONCRETE/run1/"))).count();
    assert!(from_bag.len() < whole_run && from_bag.len() + 30 > whole_run, "{} of {whole_run} windows", from_bag.len());
    assert_same_windows(&from_csv, &from_bag, "ragged bag vs ragged CSV");
    let e = err(&format!("rosbag:{}?span=strict", bags.display()));
    assert!(e.contains("run_1.mcap") && e.contains("do not span"), "{e}");
}

// ---- Issue 30: nothing outside the bag folder is read; errors quote no file ----

/// Copies of two shared bag folders (CONCRETE run 1 and DIRT_ROAD run 1) as two classes.
fn two_bag_classes(d: &Path, root: &Path) {
    for class in ["CONCRETE", "DIRT_ROAD"] {
        let (src, dst) = (d.join(format!("vulpi_bags/{class}/run_1")), root.join(format!("{class}/run_1")));
        std::fs::create_dir_all(&dst).unwrap();
        for f in ["metadata.yaml", "run_1.mcap"] {
            std::fs::copy(src.join(f), dst.join(f)).unwrap();
        }
    }
}

#[test]
fn metadata_storage_paths_that_leave_the_bag_folder_are_refused() {
    let Some(d) = shared::data_dir() else { return };
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("bags");
    two_bag_classes(&d, &root);
    let meta = root.join("CONCRETE/run_1/metadata.yaml");
    let good = std::fs::read_to_string(&meta).unwrap();
    let spec = format!("rosbag:{}", root.display());
    let whole = load(&spec).len();
    let other = root.join("DIRT_ROAD/run_1/run_1.mcap");
    let cases: Vec<(&str, String)> = vec![
        ("`..`", good.replace("  - run_1.mcap", "  - run_1.mcap\n  - ../../DIRT_ROAD/run_1/run_1.mcap")),
        ("an absolute path", good.replace("  - run_1.mcap", &format!("  - run_1.mcap\n  - {}", other.display()))),
    ];
    for (what, text) in cases {
        std::fs::write(&meta, text).unwrap();
        let e = err(&spec);
        assert!(e.contains("metadata.yaml") && e.contains("out of the bag folder"), "{what}: {e}");
    }
    // A link inside the folder that leads out of it.
    std::os::unix::fs::symlink(&other, root.join("CONCRETE/run_1/run_1_1.mcap")).unwrap();
    std::fs::write(&meta, good.replace("  - run_1.mcap", "  - run_1.mcap\n  - run_1_1.mcap")).unwrap();
    let e = err(&spec);
    assert!(e.contains("metadata.yaml") && e.contains("outside the bag folder"), "symlink: {e}");
    // Put back, the bag loads as before (no other class's windows merged in).
    std::fs::remove_file(root.join("CONCRETE/run_1/run_1_1.mcap")).unwrap();
    std::fs::write(&meta, &good).unwrap();
    assert_eq!(load(&spec).len(), whole);
}

#[test]
fn a_metadata_file_linked_to_another_file_is_quoted_by_a_short_excerpt_only() {
    let Some(d) = shared::data_dir() else { return };
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("bags");
    two_bag_classes(&d, &root);
    let meta = root.join("CONCRETE/run_1/metadata.yaml");
    std::fs::remove_file(&meta).unwrap();
    // A 600 KB CSV that YAML reads as one long plain scalar.
    std::os::unix::fs::symlink(d.join("vulpi_terrain/DIRT_ROAD/imu_1.csv"), &meta).unwrap();
    let e = err(&format!("rosbag:{}", root.display()));
    assert!(e.contains("metadata.yaml") && e.contains("not a rosbag2 metadata file"), "{e}");
    assert!(e.len() < 600, "the error quotes {} characters", e.len());
    assert!(!e.contains("0.02,"), "no rows of the linked file: {e}");
}

#[test]
fn a_damaged_chunk_whose_crc_no_longer_matches_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("a/run_1.mcap");
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    {
        // Uncompressed chunks, so a flipped byte changes a value rather than the compression.
        let mut w = mcap::WriteOptions::new().compression(None).create(std::io::BufWriter::new(std::fs::File::create(&p).unwrap())).unwrap();
        let schema = w.add_schema("geometry_msgs/msg/WrenchStamped", "ros2msg", b"").unwrap();
        let ch = w.add_channel(schema, "/foot/wrench", "cdr", &BTreeMap::new()).unwrap();
        for (i, (t, data)) in foot_run(0, 1.0).iter().enumerate() {
            let h = mcap::records::MessageHeader { channel_id: ch, sequence: i as u32, log_time: *t as u64, publish_time: *t as u64 };
            w.write_to_known_channel(&h, data).unwrap();
        }
        w.finish().unwrap();
    }
    std::fs::copy(&p, dir.path().join("b_run_1.mcap")).unwrap();
    std::fs::create_dir_all(dir.path().join("b")).unwrap();
    std::fs::rename(dir.path().join("b_run_1.mcap"), dir.path().join("b/run_1.mcap")).unwrap();
    let spec = format!("rosbag:{}", dir.path().display());
    load(&spec);
    let mut bytes = std::fs::read(&p).unwrap();
    // The last byte of the first message's force.x (a double) inside the first chunk.
    let first = wrench(0, 1.0);
    let at = bytes.windows(first.len()).position(|w| w == first.as_slice()).expect("the first message") + 4 + 8 + 8 + 4 + 7;
    bytes[at] ^= 0x40;
    std::fs::write(&p, &bytes).unwrap();
    let e = err(&spec);
    assert!(e.contains("run_1.mcap") && e.to_lowercase().contains("crc"), "{e}");
}

#[test]
fn a_topic_renamed_to_nothing_is_refused() {
    // Issue 30, item 8: `names=/imu/data:` named a modality "".
    let Some(d) = shared::data_dir() else { return };
    let e = err(&format!("rosbag:{}?names=/imu/data:", d.join("vulpi_bags_sqlite3").display()));
    assert!(e.contains("vulpi_bags_sqlite3") && e.contains("empty name"), "{e}");
}

/// A foot-contact sensor of a lab's own, `lab_msgs/msg/FootContact`: known to no struct here,
/// only by the definition the MCAP bag embeds (as `ros2 bag record` writes it).
const FOOT_CONTACT: &str = "std_msgs/Header header\nfloat64[3] force  # N\nstring frame_note\nfloat32[] raw\nuint8 CONTACT=1\nuint8 state\nPad pad\n================================================================================\nMSG: lab_msgs/Pad\nint16 pressure\nbool touching\n";

#[derive(Serialize)]
struct Pad {
    pressure: i16,
    touching: bool,
}

#[derive(Serialize)]
struct FootContact {
    header: Header,
    force: [f64; 3],
    frame_note: String,
    raw: Vec<f32>,
    state: u8,
    pad: Pad,
}

fn foot_contact(t_ns: i64, i: i64) -> Vec<u8> {
    let m = FootContact {
        header: Header { stamp: Time { sec: (t_ns / 1_000_000_000) as i32, nanosec: (t_ns % 1_000_000_000) as u32 }, frame_id: "foot".into() },
        force: [i as f64, 0.5, -2.0],
        frame_note: "x".repeat((i % 3) as usize),
        raw: vec![1.0; (i % 4) as usize],
        state: (i % 2) as u8,
        pad: Pad { pressure: -(i as i16), touching: i % 2 == 0 },
    };
    cdr::serialize::<_, _, cdr::CdrLe>(&m, cdr::Infinite).unwrap()
}

#[test]
fn a_type_known_only_by_its_embedded_schema_or_a_msg_file_loads_its_numeric_fields() {
    let dir = tempfile::tempdir().unwrap();
    let t0 = 1_700_000_000_000_000_000i64;
    let messages: Vec<(i64, Vec<u8>)> = (0..200).map(|i| (t0 + i * 10_000_000, foot_contact(t0 + i * 10_000_000, i))).collect();
    let bag = dir.path().join("stone/run_1.mcap");
    std::fs::create_dir_all(bag.parent().unwrap()).unwrap();
    let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(&bag).unwrap())).unwrap();
    let schema = w.add_schema("lab_msgs/msg/FootContact", "ros2msg", FOOT_CONTACT.as_bytes()).unwrap();
    let channel = w.add_channel(schema, "/foot/contact", "cdr", &BTreeMap::new()).unwrap();
    for (i, (t, data)) in messages.iter().enumerate() {
        let header = mcap::records::MessageHeader { channel_id: channel, sequence: i as u32, log_time: *t as u64, publish_time: *t as u64 };
        w.write_to_known_channel(&header, data).unwrap();
    }
    w.finish().unwrap();
    let q = "topics=/foot/contact&names=/foot/contact:foot&window=0.5&stride=0.5&partition=2";
    let ds = load(&format!("rosbag:{}?{q}", dir.path().display()));
    assert_eq!(ds.channel_names, ["foot.force.0", "foot.force.1", "foot.force.2", "foot.state", "foot.pad.pressure", "foot.pad.touching"]);
    // 2 s: one piece of 200 steps, four windows of 50.
    assert_eq!(ds.len(), 4);
    let s = &ds.samples[1].signal;
    // The second window starts at message 50: the strings and the float32 sequence were read past.
    assert_eq!((s.at(0, 0), s.at(0, 1), s.at(0, 2), s.at(0, 3), s.at(0, 4), s.at(0, 5)), (50.0, 0.5, -2.0, 0.0, -50.0, 1.0));
    assert_eq!((s.at(1, 0), s.at(1, 3), s.at(1, 4), s.at(1, 5)), (51.0, 1.0, -51.0, 0.0));

    // The same type from .msg files (a bag without the schema, as sqlite3 storage writes them).
    let bare = dir.path().join("bare");
    write_mcap(&bare.join("stone/run_1.mcap"), "/foot/contact", "lab_msgs/msg/FootContact", &messages);
    let e = err(&format!("rosbag:{}?{q}", bare.display()));
    assert!(e.contains("`lab_msgs/msg/FootContact`") && e.contains("msg_path="), "{e}");
    let msgs = dir.path().join("msgs");
    let (own, pad) =
        FOOT_CONTACT.split_once("================================================================================\nMSG: lab_msgs/Pad\n").unwrap();
    std::fs::create_dir_all(msgs.join("lab_msgs/msg")).unwrap();
    std::fs::write(msgs.join("lab_msgs/msg/FootContact.msg"), own).unwrap();
    std::fs::write(msgs.join("lab_msgs/msg/Pad.msg"), pad).unwrap();
    let from_files = load(&format!("rosbag:{}?{q}&msg_path={}", bare.display(), msgs.display()));
    assert_same_windows(&ds, &from_files, "embedded schema vs .msg files");
    std::fs::remove_file(msgs.join("lab_msgs/msg/Pad.msg")).unwrap();
    let e = err(&format!("rosbag:{}?{q}&msg_path={}", bare.display(), msgs.display()));
    assert!(e.contains("no definition of lab_msgs/Pad"), "{e}");
}
