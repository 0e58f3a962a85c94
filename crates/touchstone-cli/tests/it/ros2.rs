//! In the robot's loop (issue 32): `ros2 play` of a shared bag, `ros2 node` with a model trained
//! on the shared bags, and `ros2 echo`, three processes inside a private network namespace made
//! by scripts/in-netns.sh (loopback only, multicast on; every process bounded by --max-seconds or
//! --timeout). The echoed predictions must equal the offline replay of the same bag.

use crate::common::*;
use std::collections::BTreeMap;

/// The repository's network-namespace script.
fn in_netns() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scripts/in-netns.sh")
}

/// Runs `script` (bash, `$T` the touchstone binary) inside a private network namespace.
fn netns(dir: &Path, script: &str) -> Output {
    let o = Command::new(in_netns())
        .args(["bash", "-c", &format!("set -u\nT={}\n{script}", env!("CARGO_BIN_EXE_touchstone"))])
        .current_dir(dir)
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .expect("run scripts/in-netns.sh");
    assert!(o.status.success(), "in-netns script failed:\n{}", String::from_utf8_lossy(&o.stderr));
    o
}

fn lines(p: &Path) -> Vec<Value> {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())).lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

/// HAPTR2-Light trained on the two sqlite3 bags with the causal resampling the live node serves
/// without waiting (`resample=hold`) → the model folder.
fn live_model(d: &Path, dir: &Path) -> PathBuf {
    live_model_of(d, dir, "haptr2-light")
}

/// The model `name` (a deep one for 3 epochs) trained as [`live_model`] trains HAPTR2-Light.
fn live_model_of(d: &Path, dir: &Path, name: &str) -> PathBuf {
    let model = dir.join("m");
    let data = format!("rosbag:{}?topics=/imu/data,/wheels/joint_states&resample=hold", d.join("vulpi_bags_sqlite3").display());
    let mut args = vec!["train", "--data", &data, "--model", name, "--latency-calls", "10", "--out", model.to_str().unwrap()];
    if name == "haptr2-light" {
        args.extend(["--epochs", "3"]);
    }
    ok(&args);
    model
}

#[test]
fn a_played_bag_through_the_live_node_gives_the_offline_replay_predictions() {
    played_bag_through_the_live_node_gives_the_offline_replay("haptr2-light");
}

#[test]
fn a_minirocket_folder_on_the_live_node_gives_the_offline_replay_predictions() {
    played_bag_through_the_live_node_gives_the_offline_replay("minirocket");
}

fn played_bag_through_the_live_node_gives_the_offline_replay(name: &str) {
    let Some(d) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let model = live_model_of(&d, dir.path(), name);
    // The MCAP copy of a run (the model trained on sqlite3 bags): 1,018 IMU and 306 wheel
    // messages over 20 s, played four times as fast.
    let bag = format!("rosbag:{}", d.join("vulpi_bags/CONCRETE/run_1").display());
    let o = netns(
        dir.path(),
        &format!(
            "$T ros2 echo /touchstone/prediction --timeout 20 --count 187 --out echo.jsonl --domain-id 42 > echo.json &\n\
             $T ros2 echo /touchstone/status --timeout 20 --count 3 --out status.jsonl --domain-id 42 > status.json &\n\
             $T ros2 node --model {} --domain-id 42 --max-seconds 20 --max-predictions 187 > node.json &\n\
             $T ros2 play {bag} --rate 4 --domain-id 42 > play.json\n\
             wait",
            model.display()
        ),
    );
    assert!(o.stdout.is_empty(), "every output went to its file");
    let played = json(&dir.path().join("play.json"));
    assert_eq!(played["published"]["/imu/data"], 1018);
    assert_eq!(played["published"]["/wheels/joint_states"], 306);
    assert_eq!(played["subscribers_found"], true);
    let node = json(&dir.path().join("node.json"));
    // It stops at its 187th prediction, before the bag's last few messages.
    assert!(node["topics"]["/imu/data"]["received"].as_u64().unwrap() >= 1010, "{node}");
    assert!(node["topics"]["/wheels/joint_states"]["received"].as_u64().unwrap() >= 300, "{node}");
    assert_eq!(node["topics"]["/imu/data"]["dropped"], 0);
    assert_eq!(node["topics"]["/wheels/joint_states"]["dropped"], 0);
    assert_eq!(node["stopped"], "max-predictions");
    assert_eq!(node["stride"], 5, "the training data's 0.1 s stride at 50 Hz");
    // Offline: the same bag replayed through the streaming classifier.
    let offline_path = dir.path().join("offline.jsonl");
    let summary: Value =
        serde_json::from_str(ok(&["predict", "--model", model.to_str().unwrap(), "--input", &bag, "--out", offline_path.to_str().unwrap()]).trim())
            .unwrap();
    assert_eq!(summary["novelty_window"], if name == "haptr2-light" { 10 } else { 1 }, "{summary}");
    let offline = lines(&offline_path);
    let live: BTreeMap<i64, Value> = lines(&dir.path().join("echo.jsonl")).into_iter().map(|p| (p["stamp_ns"].as_i64().unwrap(), p)).collect();
    assert_eq!(offline.len(), 187);
    if name == "haptr2-light" {
        // The replay (every training stride) smooths as a stream does: the geometric mean of the
        // factors of the last 10 windows, fewer at the start.
        for (i, o) in offline.iter().enumerate() {
            let n = o["novelty_windows"].as_u64().unwrap() as usize;
            assert_eq!(n, (i + 1).min(10), "{o}");
            let mean = offline[i + 1 - n..=i].iter().map(|w| w["memory_distance"].as_f64().unwrap().ln()).sum::<f64>() / n as f64;
            let novelty = o["novelty"].as_f64().unwrap();
            assert!((novelty - mean.exp()).abs() <= 1e-5 * novelty, "window {i}: {novelty} against {}", mean.exp());
        }
    }
    let present: Vec<&Value> = offline.iter().filter(|o| live.contains_key(&o["stamp_ns"].as_i64().unwrap())).collect();
    assert!(present.len() * 100 >= offline.len() * 99, "{} of {} offline windows arrived live", present.len(), offline.len());
    for o in present {
        let p = &live[&o["stamp_ns"].as_i64().unwrap()];
        assert_eq!(p["class"], o["class"], "window at {}", o["stamp_ns"]);
        assert_eq!(p["probabilities"], o["probabilities"], "the live window is the offline window");
        for field in ["novelty", "energy", "memory_distance", "novelty_windows"] {
            assert_eq!(p[field], o[field], "{field} of the window at {}", o["stamp_ns"]);
        }
        if name == "haptr2-light" {
            // The novelty score is the memory's factor (calibrated on enough validation windows,
            // the memory in the folder), smoothed over the stream, and the live node serves it
            // beside the energy and the window's own factor.
            assert!(p["energy"].is_f64() && p["memory_distance"].is_f64() && p["novelty_windows"].is_u64(), "{p}");
        } else {
            assert!(p["novelty"].is_null() && p["memory_distance"].is_null(), "a classical model has no novelty score: {p}");
        }
        let (received, published, echoed) =
            (p["received_ns"].as_i64().unwrap(), p["published_ns"].as_i64().unwrap(), p["echo_received_ns"].as_i64().unwrap());
        assert!(received <= published && published <= echoed, "{p}");
    }
    // The heartbeat: the model, and counts per topic.
    let status = lines(&dir.path().join("status.jsonl"));
    assert!(status.iter().all(|s| s["model"] == name && s["topics"]["/imu/data"].is_object()), "{status:?}");
}

#[test]
fn a_silent_topic_is_reported_stale_a_wrong_type_is_refused_and_sigterm_stops_cleanly() {
    let Some(d) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let model = live_model(&d, dir.path());
    let bag = format!("rosbag:{}", d.join("vulpi_bags/CONCRETE/run_1").display());
    let talker = format!("rosbag:{}", d.join("rosbag2_fixtures/mcap_talker").display());
    let m = model.display();
    netns(
        dir.path(),
        &format!(
            // The wheels' topic dead: the IMU alone arrives, nothing is classified, the status says so.
            "$T ros2 echo /touchstone/status --timeout 6 --out status.jsonl --domain-id 7 > /dev/null &\n\
             $T ros2 node --model {m} --domain-id 7 --max-seconds 6 > dead.json &\n\
             $T ros2 play {bag} --topics /imu/data --rate 4 --domain-id 7 > /dev/null\n\
             wait\n\
             # A String publisher on the topic the model reads as an IMU.\n\
             $T ros2 node --model {m} --topics /topic,/wheels/joint_states --names /topic:imu_data --domain-id 8 --max-seconds 10 > wrong.json 2> wrong.err &\n\
             node=$!\n\
             $T ros2 play {talker} --domain-id 8 --wait-for-subscribers 5 > /dev/null\n\
             wait $node && echo 0 > wrong.rc || echo $? > wrong.rc\n\
             # SIGTERM: the node stops at once, with its summary.\n\
             $T ros2 node --model {m} --domain-id 9 --max-seconds 30 > term.json &\n\
             node=$!\n\
             sleep 2\n\
             kill -TERM $node\n\
             wait $node && echo 0 > term.rc || echo $? > term.rc"
        ),
    );
    let dead = json(&dir.path().join("dead.json"));
    assert_eq!(dead["predictions"], 0, "{dead}");
    assert!(dead["topics"]["/imu/data"]["received"].as_u64().unwrap() > 500, "{dead}");
    assert_eq!(dead["topics"]["/wheels/joint_states"]["received"], 0);
    let status = lines(&dir.path().join("status.jsonl"));
    assert!(
        status.iter().any(|s| s["stale"] == serde_json::json!(["/wheels/joint_states"]) && s["paused"] == true),
        "a status names the dead topic: {status:?}"
    );
    let rc = std::fs::read_to_string(dir.path().join("wrong.rc")).unwrap();
    assert_eq!(rc.trim(), "1", "the node refuses the wrong type");
    let err = std::fs::read_to_string(dir.path().join("wrong.err")).unwrap();
    let errors: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(errors.len(), 1, "{err}");
    assert!(errors[0].contains("`/topic`") && errors[0].contains("std_msgs/msg/String") && errors[0].contains("sensor_msgs/msg/Imu"), "{err}");
    assert_eq!(std::fs::read_to_string(dir.path().join("term.rc")).unwrap().trim(), "0");
    let term = json(&dir.path().join("term.json"));
    assert_eq!(term["stopped"], "signal");
    assert!(term["uptime_s"].as_f64().unwrap() < 10.0);
}

#[test]
fn bad_requests_get_one_line_before_anything_starts() {
    let Some(d) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let model = live_model(&d, dir.path());
    let m = model.to_str().unwrap();
    // Nothing here opens a DDS participant: each is refused first.
    assert!(fails(&["ros2", "node", "--model", m, "--topics", "/imu/data", "--max-seconds", "1"]).contains("wheels_joint_states"));
    assert!(fails(&["ros2", "play", "ts:/nowhere"]).contains("play reads rosbag:PATH"));
    assert!(fails(&["ros2", "play", &format!("rosbag:{}", d.join("vulpi_bags/CONCRETE/run_1").display()), "--rate=-1"]).contains("--rate -1"));
    assert!(fails(&["ros2", "echo", "/x", "--out", "o.jsonl"]).contains("--count or --timeout"));
    assert!(fails(&["ros2", "node", "--model", m, "--domain-id", "300"]).contains("0–232"));
}

/// A lab's own sensor, known to the node only by its `.msg` file.
const PRESSURE_MSG: &str = "std_msgs/Header header\nfloat64[2] pressure  # kPa, front and back\nuint8 contact\n";

/// CDR (little endian) of a `lab_msgs/msg/FootPressure`: header (stamp, frame_id "f"), two
/// float64 (aligned to 8), one uint8.
fn foot_pressure(t_ns: i64, p: [f64; 2], contact: u8) -> Vec<u8> {
    let mut b = vec![0u8, 1, 0, 0];
    b.extend(((t_ns / 1_000_000_000) as i32).to_le_bytes());
    b.extend(((t_ns % 1_000_000_000) as u32).to_le_bytes());
    b.extend(2u32.to_le_bytes());
    b.extend(b"f\0");
    b.extend([0u8; 2]); // body offset 14 -> 16
    for v in p {
        b.extend(v.to_le_bytes());
    }
    b.push(contact);
    b
}

/// A class folder of bags of `/foot/pressure`, 100 Hz for 6 s each, the schema embedded.
fn pressure_bags(root: &Path) {
    for (class, k) in [("grass", 1.0f64), ("stone", 3.0)] {
        for run in 1..=2i64 {
            let path = root.join(format!("{class}/run_{run}.mcap"));
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(&path).unwrap())).unwrap();
            let schema = w.add_schema("lab_msgs/msg/FootPressure", "ros2msg", PRESSURE_MSG.as_bytes()).unwrap();
            let channel = w.add_channel(schema, "/foot/pressure", "cdr", &std::collections::BTreeMap::new()).unwrap();
            let t0 = 1_700_000_000_000_000_000 + (run + if k > 2.0 { 10 } else { 0 }) * 3_600_000_000_000;
            for i in 0..600i64 {
                let t = t0 + i * 10_000_000;
                let x = (i as f64 * 0.3 * k).sin() * k;
                let header = mcap::records::MessageHeader { channel_id: channel, sequence: i as u32, log_time: t as u64, publish_time: t as u64 };
                w.write_to_known_channel(&header, &foot_pressure(t, [x, 2.0 * k], (i % 2) as u8)).unwrap();
            }
            w.finish().unwrap();
        }
    }
}

#[test]
fn the_live_node_reads_a_type_it_knows_only_from_a_msg_file() {
    let dir = tempfile::tempdir().unwrap();
    let bags = dir.path().join("bags");
    pressure_bags(&bags);
    let model = dir.path().join("m");
    let data = format!("rosbag:{}?topics=/foot/pressure&names=/foot/pressure:foot&window=0.5&stride=0.25&partition=3", bags.display());
    ok(&["train", "--data", &data, "--model", "haptr-light", "--epochs", "2", "--latency-calls", "10", "--out", model.to_str().unwrap()]);
    let msgs = dir.path().join("msgs/lab_msgs/msg");
    std::fs::create_dir_all(&msgs).unwrap();
    std::fs::write(msgs.join("FootPressure.msg"), PRESSURE_MSG).unwrap();
    let bag = format!("rosbag:{}", bags.join("stone/run_1.mcap").display());
    // 6 s at 100 Hz: windows of 50 every 25 rows from row 49 — 23 of them.
    netns(
        dir.path(),
        &format!(
            "$T ros2 echo /touchstone/prediction --timeout 20 --count 23 --out echo.jsonl --domain-id 3 > /dev/null &\n\
             $T ros2 node --model {} --msg-path {} --domain-id 3 --max-seconds 20 --max-predictions 23 > node.json &\n\
             $T ros2 play {bag} --rate 2 --domain-id 3 > /dev/null\n\
             wait",
            model.display(),
            dir.path().join("msgs").display()
        ),
    );
    let offline_path = dir.path().join("offline.jsonl");
    ok(&["predict", "--model", model.to_str().unwrap(), "--input", &bag, "--out", offline_path.to_str().unwrap()]);
    let offline = lines(&offline_path);
    let live: BTreeMap<i64, Value> = lines(&dir.path().join("echo.jsonl")).into_iter().map(|p| (p["stamp_ns"].as_i64().unwrap(), p)).collect();
    assert_eq!(offline.len(), 23);
    assert_eq!(live.len(), 23, "{}", std::fs::read_to_string(dir.path().join("node.json")).unwrap());
    for o in &offline {
        let p = &live[&o["stamp_ns"].as_i64().unwrap()];
        assert_eq!((&p["class"], &p["probabilities"]), (&o["class"], &o["probabilities"]));
    }
}
