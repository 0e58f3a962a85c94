//! ROS 2 bags (rosbag2), as `ros2 bag record` writes them: MCAP storage (the default since
//! Iron) or sqlite3 (`.db3`), messages serialised as CDR.
//!
//! `PATH` is a folder of class sub-folders of bags (the class is the folder name, as `vulpi`);
//! or, with `labels=FILE.csv` or `label_topic=TOPIC`, one bag, a folder of bags, or a folder of
//! sub-folders of bags. `labels=` rows are `bag,start_s,end_s,label` (the bag's folder or file
//! name; seconds from its first message on the chosen clock); `label_topic=` is a
//! `std_msgs/msg/String` topic whose last message before a window is its label (placed by receive
//! time). A window that straddles two labels, or has none, is dropped.
//! A bag is a rosbag2 directory (`metadata.yaml` naming its storage files, several per bag
//! too), or a single `.mcap` / `.db3` file. Bags are ordered by the number their name ends
//! with, then by name; each bag's windows are grouped as `CLASS/BAG/partK`, with `run_N` written
//! `runN` so that a bag cut from a `vulpi` CSV run groups exactly as that run does.
//!
//! Options:
//! - `topics=/imu/data,/wheels/joint_states`: the topics read, each one modality; the first is
//!   the signal's clock, the others are resampled onto it (`rates=resampled`, default) or kept
//!   at their own rates as streams (`rates=native`). Default: every topic of a supported type,
//!   fastest first (then by name).
//! - `names=/imu/data:imu,...`: modality names (default: the topic without its leading `/`,
//!   other `/` as `_`). Channels are `MODALITY.FIELD`, e.g. `imu.angular_velocity.x`.
//! - `joint=velocity,effort`: the `JointState` fields read, per joint name (default: the
//!   fields the first message fills).
//! - `clock=header|receive`: time from the header stamp (default) or the bag's receive time.
//! - `partition`, `window`, `stride` (seconds) as `vulpi` (the published protocol's defaults).
//! - `resample=linear|hold`: the other topics interpolated linearly at each clock stamp
//!   (default), or held at their latest message before it — causal, so a live node
//!   (`touchstone ros2 node`) classifies a window the moment its last clock message arrives
//!   instead of waiting for the next message of every slower topic.
//!
//! Decoded types: `sensor_msgs/msg/Imu` (angular velocity, linear acceleration, and orientation
//! when its covariance does not mark it unset with -1), `geometry_msgs/msg/WrenchStamped`
//! (force, torque), `sensor_msgs/msg/JointState`, `geometry_msgs/msg/TwistStamped` and
//! `nav_msgs/msg/Odometry` (the twist), by built-in structs; any other type whose definition is
//! known — the `ros2msg` schema an MCAP bag embeds, or `.msg` files under `msg_path=DIR`
//! (`DIR/package/msg/Type.msg`, for sqlite3 bags, which embed none) — into its numeric fields
//! (`MODALITY.a.b`, fixed arrays indexed; see `msgdef`). Otherwise: an error naming the topic
//! and type. Topics of such types are read when `topics=` names them.
//!
//! What is written here and why: the bag layout (rosbag2's directory, its `topics`/`messages`
//! tables), which no maintained Rust crate reads without a ROS install. The messages are
//! `rosmsg`'s, the same structs live topics are read with.

use super::csvutil::read_dir_sorted;
use super::msgdef::MsgDef;
use super::rosmsg::{self, Decoder, JointField};
use super::windows::{self, Part, Series, Windowing};
use crate::dataset::Dataset;
use crate::error::{DataError, Result};
use crate::spec::DataSpec;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

pub use super::rosmsg::TYPES;

// ---- Bags on disk ----

/// A topic as the bag declares it (with its schema, so a replay can copy it out).
#[derive(Debug, Clone)]
pub struct Topic {
    /// The topic's name (`/imu/data`).
    pub name: String,
    /// The message type (`sensor_msgs/msg/Imu`).
    pub type_name: String,
    /// The message encoding (`cdr`).
    pub encoding: String,
    /// The schema's encoding and text (`ros2msg`; empty from sqlite3 storage, which holds none).
    pub schema_encoding: String,
    /// The schema's bytes.
    pub schema: Vec<u8>,
}

/// One message: its topic (index into the bag's topics), receive time and CDR bytes.
pub struct Message {
    /// Index into the bag's topics.
    pub topic: usize,
    /// When the recorder received it, ns since the epoch.
    pub receive_ns: i64,
    /// The serialised (CDR) message.
    pub data: Vec<u8>,
}

/// A bag read into memory: its storage file(s) (for messages), topics and messages.
struct Bag {
    file: PathBuf,
    topics: Vec<Topic>,
    messages: Vec<Message>,
}

impl Bag {
    fn topic_index(&mut self, t: Topic) -> usize {
        match self.topics.iter().position(|x| x.name == t.name) {
            Some(i) => i,
            None => {
                self.topics.push(t);
                self.topics.len() - 1
            }
        }
    }
}

/// Reads the storage files of a bag (a rosbag2 directory, or one `.mcap` / `.db3`).
fn read_bag(path: &Path) -> Result<Bag> {
    let files = if path.is_dir() { storage_files(path)? } else { vec![path.to_path_buf()] };
    let mut bag = Bag { file: files[0].clone(), topics: Vec::new(), messages: Vec::new() };
    for f in &files {
        match f.extension().and_then(|e| e.to_str()) {
            Some("mcap") => read_mcap(f, &mut bag)?,
            Some("db3") => read_db3(f, &mut bag)?,
            _ => return Err(DataError::format(f, "not a bag storage file: expected .mcap or .db3")),
        }
    }
    if bag.messages.is_empty() {
        return Err(DataError::format(&bag.file, "the bag holds no messages"));
    }
    Ok(bag)
}

/// rosbag2's `metadata.yaml`, the part that names the storage files.
#[derive(Deserialize)]
struct Metadata {
    rosbag2_bagfile_information: BagInfo,
}

#[derive(Deserialize)]
struct BagInfo {
    relative_file_paths: Vec<String>,
}

/// The storage files of a bag directory: those its `metadata.yaml` names (each must exist), or
/// without one the `.mcap` / `.db3` files in it.
fn storage_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let meta = dir.join("metadata.yaml");
    if meta.exists() {
        let text = crate::io::read_text(&meta, crate::io::MAX_TEXT_BYTES)?;
        // The YAML parser's message can quote the document (a metadata.yaml linked to another
        // file would print that file): only a short excerpt of it is shown.
        let m: Metadata = serde_yaml_ng::from_str(&text)
            .map_err(|e| DataError::format(&meta, format!("not a rosbag2 metadata file: {}", crate::io::excerpt(&e.to_string(), 160))))?;
        let files = m.rosbag2_bagfile_information.relative_file_paths;
        if files.is_empty() {
            return Err(DataError::format(&meta, "relative_file_paths is empty: the bag has no storage files"));
        }
        let inside = std::fs::canonicalize(dir).map_err(|e| DataError::io(dir, e))?;
        return files.iter().map(|f| storage_file_inside(dir, &inside, &meta, f)).collect();
    }
    let files: Vec<PathBuf> = read_dir_sorted(dir)?.into_iter().filter(|p| is_storage_file(p)).collect();
    if files.is_empty() {
        return Err(DataError::format(dir, "not a bag: no metadata.yaml and no .mcap or .db3 file"));
    }
    Ok(files)
}

/// A storage file `metadata.yaml` names, which must lie inside the bag folder: no absolute path,
/// no `..`, and no symbolic link that leads out of it (such a path would read another bag's
/// recording into this one).
fn storage_file_inside(dir: &Path, inside: &Path, meta: &Path, name: &str) -> Result<PathBuf> {
    use std::path::Component;
    let shown = crate::io::excerpt(name, 120);
    let rel = Path::new(name);
    if rel.components().any(|c| !matches!(c, Component::Normal(_) | Component::CurDir)) {
        return Err(DataError::format(meta, format!("names storage file `{shown}`, a path out of the bag folder: storage files must be inside it")));
    }
    let p = dir.join(rel);
    if !p.exists() {
        return Err(DataError::format(meta, format!("names storage file `{shown}`, which is not there")));
    }
    let real = std::fs::canonicalize(&p).map_err(|e| DataError::io(&p, e))?;
    if !real.starts_with(inside) {
        return Err(DataError::format(
            meta,
            format!("names storage file `{shown}`, a link to {} outside the bag folder: storage files must be inside it", real.display()),
        ));
    }
    if !real.is_file() {
        return Err(DataError::format(meta, format!("names storage file `{shown}`, which is not a regular file")));
    }
    Ok(p)
}

fn is_storage_file(p: &Path) -> bool {
    p.is_file() && matches!(p.extension().and_then(|e| e.to_str()), Some("mcap" | "db3"))
}

/// A bag: a storage file, or a rosbag2 folder (one with `metadata.yaml`; a folder of storage
/// files without one is a folder of single-file bags).
fn is_bag(p: &Path) -> bool {
    is_storage_file(p) || (p.is_dir() && p.join("metadata.yaml").is_file())
}

/// The longest record (a chunk's decompressed contents, or one message) an MCAP file may declare.
/// The `mcap` crate sizes its buffers from these declared lengths before reading them, and its
/// message stream sets no limit: the fuzz suite found a damaged chunk asking for 2^64 bytes.
/// ROS 2's writers chunk at about 1 MiB, and a 4K RGB image is 25 MiB.
const MAX_MCAP_RECORD: usize = 512 << 20;

fn read_mcap(path: &Path, bag: &mut Bag) -> Result<()> {
    let (file, _) = crate::io::open_regular(path, crate::io::max_input_bytes())?;
    crate::io::catch_foreign_panic(|| read_mcap_stream(path, file, bag))
        .map_err(|msg| DataError::format(path, format!("not a readable MCAP file (the MCAP reader failed: {msg})")))?
}

/// Streams the messages of an MCAP file from `file` (the file is never held whole in memory).
fn read_mcap_stream(path: &Path, mut file: std::fs::File, bag: &mut Bag) -> Result<()> {
    use mcap::sans_io::{LinearReaderOptions, MessageReadEvent, MessageReader};
    use std::io::Read;
    let bad = |e: mcap::McapError| DataError::format(path, format!("not a readable MCAP file: {e}"));
    // A chunk's CRC is checked where the writer stored one (0 means none): a flipped bit in a
    // compressed chunk would otherwise decode to other numbers without a word.
    let options = LinearReaderOptions::default().with_record_length_limit(MAX_MCAP_RECORD).with_validate_chunk_crcs(true);
    let mut reader = MessageReader::new_with_options(options);
    let mut ids: BTreeMap<u16, usize> = BTreeMap::new();
    while let Some(event) = reader.next_event() {
        let m = match event.map_err(bad)? {
            MessageReadEvent::ReadRequest(need) => {
                let n = file.read(reader.insert(need)).map_err(|e| DataError::io(path, e))?;
                reader.notify_read(n);
                continue;
            }
            MessageReadEvent::Message(m) => m,
        };
        let topic = match ids.get(&m.channel.id) {
            Some(&i) => i,
            None => {
                let schema = m.channel.schema.as_ref();
                let t = Topic {
                    name: m.channel.topic.clone(),
                    type_name: schema.map(|s| s.name.clone()).unwrap_or_default(),
                    encoding: m.channel.message_encoding.clone(),
                    schema_encoding: schema.map(|s| s.encoding.clone()).unwrap_or_default(),
                    schema: schema.map(|s| s.data.to_vec()).unwrap_or_default(),
                };
                let i = bag.topic_index(t);
                ids.insert(m.channel.id, i);
                i
            }
        };
        bag.messages.push(Message { topic, receive_ns: m.log_time as i64, data: m.data.into_owned() });
    }
    Ok(())
}

fn read_db3(path: &Path, bag: &mut Bag) -> Result<()> {
    use rusqlite::{Connection, OpenFlags};
    let bad = |e: rusqlite::Error| DataError::format(path, format!("not a readable rosbag2 sqlite3 file: {e}"));
    // SQLite opens the path itself: refuse a device, FIFO or oversized file first.
    drop(crate::io::open_regular(path, crate::io::max_input_bytes())?);
    let db = Connection::open_with_flags(path, OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX).map_err(bad)?;
    let mut ids: BTreeMap<i64, usize> = BTreeMap::new();
    let mut q = db.prepare("SELECT id, name, type, serialization_format FROM topics ORDER BY id").map_err(bad)?;
    let rows = q.query_map([], |r| Ok((r.get::<_, i64>(0)?, r.get::<_, String>(1)?, r.get::<_, String>(2)?, r.get::<_, String>(3)?))).map_err(bad)?;
    for row in rows {
        let (id, name, type_name, encoding) = row.map_err(bad)?;
        ids.insert(id, bag.topic_index(Topic { name, type_name, encoding, schema_encoding: "ros2msg".into(), schema: Vec::new() }));
    }
    let mut q = db.prepare("SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp, id").map_err(bad)?;
    let rows = q.query_map([], |r| Ok((r.get::<_, i64>(0)?, r.get::<_, i64>(1)?, r.get::<_, Vec<u8>>(2)?))).map_err(bad)?;
    for row in rows {
        let (topic_id, receive_ns, data) = row.map_err(bad)?;
        let topic = *ids
            .get(&topic_id)
            .ok_or_else(|| DataError::format(path, format!("a message names topic id {topic_id}, which the topics table lacks")))?;
        bag.messages.push(Message { topic, receive_ns, data });
    }
    Ok(())
}

/// What a `rosbag:` spec's topic options ask for, resolved once (the live ROS 2 node reads a
/// model's inputs with the same options).
#[derive(Debug, Clone, PartialEq)]
pub struct TopicOptions {
    /// `topics=`: the topics read, clock first (`None`: every decodable one, fastest first).
    pub topics: Option<Vec<String>>,
    /// `names=`: modality names by topic.
    pub names: BTreeMap<String, String>,
    /// `joint=`: the `JointState` fields read (`None`: those the first message fills).
    pub joint: Option<Vec<JointField>>,
    /// `clock=header` (true, the default) or `clock=receive`.
    pub header_clock: bool,
    /// `resample=hold` (true) or `resample=linear` (false, the default): how the other topics go
    /// onto the clock.
    pub hold: bool,
    /// `msg_path=DIR`: `.msg` files of types the bag holds no definition of (sqlite3 bags).
    pub msg_path: Option<PathBuf>,
}

impl TopicOptions {
    /// A topic's modality name: its `names=` entry, else the topic without its leading `/` and
    /// with other `/` as `_`.
    pub fn modality(&self, topic: &str) -> String {
        self.names.get(topic).cloned().unwrap_or_else(|| topic.trim_start_matches('/').replace('/', "_"))
    }
}

/// The topic options of a `rosbag:` spec (`topics`, `names`, `joint`, `clock`).
pub fn topic_options(spec: &DataSpec) -> Result<TopicOptions> {
    let bad = |msg: String| DataError::Spec { spec: spec.raw().into(), msg };
    let topics = spec.option("topics").map(|t| t.split(',').filter(|s| !s.is_empty()).map(str::to_string).collect::<Vec<_>>());
    if topics.as_ref().is_some_and(|t| t.is_empty()) {
        return Err(bad("topics=: name at least one topic".into()));
    }
    let mut names = BTreeMap::new();
    for pair in spec.option("names").unwrap_or("").split(',').filter(|s| !s.is_empty()) {
        let (topic, name) = pair.rsplit_once(':').ok_or_else(|| bad(format!("names: `{pair}` should be TOPIC:NAME")))?;
        names.insert(topic.to_string(), name.to_string());
    }
    let joint = match spec.option("joint") {
        None => None,
        Some(j) => Some(j.split(',').map(|f| JointField::parse(f).map_err(|e| bad(format!("joint: {e}")))).collect::<Result<Vec<_>>>()?),
    };
    let header_clock = match spec.option("clock").unwrap_or("header") {
        "header" => true,
        "receive" => false,
        other => return Err(bad(format!("clock=`{other}`: expected header or receive"))),
    };
    Ok(TopicOptions { topics, names, joint, header_clock, hold: windows::hold_of(spec)?, msg_path: spec.option("msg_path").map(PathBuf::from) })
}

/// The topics of the first bag to read, in clock-first order: those named, or every decodable one
/// fastest first.
fn choose_topics(bag: &Bag, o: &TopicOptions) -> Result<Vec<String>> {
    let counts = |i: usize| bag.messages.iter().filter(|m| m.topic == i).count();
    if let Some(want) = &o.topics {
        for t in want {
            if !bag.topics.iter().any(|x| &x.name == t) {
                return Err(DataError::format(&bag.file, format!("no topic `{t}` (the bag has: {})", topic_list(bag))));
            }
        }
        return Ok(want.clone());
    }
    let mut found: Vec<(usize, String)> =
        bag.topics.iter().enumerate().filter(|(_, t)| TYPES.contains(&t.type_name.as_str())).map(|(i, t)| (counts(i), t.name.clone())).collect();
    if found.is_empty() {
        return Err(DataError::format(
            &bag.file,
            format!("no topic of a type this reader decodes ({}); the bag has: {}", TYPES.join(", "), topic_list(bag)),
        ));
    }
    found.sort_by(|a, b| b.0.cmp(&a.0).then_with(|| a.1.cmp(&b.1)));
    Ok(found.into_iter().map(|(_, t)| t).collect())
}

fn topic_list(bag: &Bag) -> String {
    bag.topics.iter().map(|t| format!("{} ({})", t.name, t.type_name)).collect::<Vec<_>>().join(", ")
}

/// The chosen topics of one bag as series on one time base (seconds since the earliest message
/// of them), with each topic's decoder (fixed by the first bag: `decoders` is filled then).
fn bag_series(bag: &Bag, topics: &[String], o: &TopicOptions, decoders: &mut Vec<Decoder>) -> Result<(Vec<Series>, Vec<i64>)> {
    let mut raw: Vec<(Vec<i64>, Vec<f64>, usize)> = Vec::new();
    for (k, name) in topics.iter().enumerate() {
        let ti = bag
            .topics
            .iter()
            .position(|t| &t.name == name)
            .ok_or_else(|| DataError::format(&bag.file, format!("no topic `{name}` (the bag has: {})", topic_list(bag))))?;
        let topic = &bag.topics[ti];
        let msgs: Vec<&Message> = bag.messages.iter().filter(|m| m.topic == ti).collect();
        let Some(first) = msgs.first() else {
            return Err(DataError::format(&bag.file, format!("topic `{name}` has no messages")));
        };
        let d = first_decoder(topic, &first.data, o).map_err(|e| DataError::format(&bag.file, e))?;
        if o.header_clock && !d.has_stamp() {
            return Err(DataError::format(
                &bag.file,
                format!("topic `{name}`: type `{}` has no std_msgs/Header header to take the time from: load with clock=receive", topic.type_name),
            ));
        }
        match decoders.get(k) {
            None => decoders.push(d),
            Some(want) if *want != d => {
                return Err(DataError::format(
                    &bag.file,
                    format!(
                        "topic `{name}` gives channels [{}], the first bag's gave [{}]",
                        d.channel_names().join(", "),
                        want.channel_names().join(", ")
                    ),
                ))
            }
            Some(_) => {}
        }
        let d = &decoders[k];
        let width = d.channel_names().len();
        let (mut t, mut v) = (Vec::with_capacity(msgs.len()), Vec::with_capacity(msgs.len() * width));
        for (i, m) in msgs.iter().enumerate() {
            let (stamp, values) = rosmsg::from_cdr(&topic.type_name, d.definition(), &m.data)
                .and_then(|msg| d.decode(&msg))
                .map_err(|e| DataError::format(&bag.file, format!("topic `{name}`, message {i}: {e}")))?;
            let ns = if o.header_clock { stamp } else { m.receive_ns };
            if let Some(&prev) = t.last() {
                if ns <= prev {
                    let clock = if o.header_clock { "header stamp" } else { "receive time" };
                    return Err(DataError::format(
                        &bag.file,
                        format!("topic `{name}`, message {i}: {clock} {ns} ns does not increase (after {prev} ns)"),
                    ));
                }
            }
            if let Some(j) = values.iter().position(|x| !x.is_finite()) {
                return Err(DataError::format(&bag.file, format!("topic `{name}`, message {i}: {} is {}", d.channel_names()[j], values[j])));
            }
            t.push(ns);
            v.extend(values);
        }
        raw.push((t, v, width));
    }
    let t0 = raw.iter().filter_map(|(t, _, _)| t.first().copied()).min().unwrap_or(0);
    let clock_ns = raw[0].0.clone();
    let series = raw
        .into_iter()
        .zip(topics)
        .map(|((t, v, channels), name)| Series {
            t: t.iter().map(|&ns| ((ns - t0) as f64 / 1e9) as f32).collect(),
            v: v.into_iter().map(|x| x as f32).collect(),
            channels,
            source: format!("{} topic {name}", bag.file.display()),
            unit: "messages",
        })
        .collect();
    Ok((series, clock_ns))
}

/// The decoder a topic's first message calls for: a built-in type's, or one from the type's
/// definition (the bag's embedded `ros2msg` schema, else `.msg` files under `msg_path`).
fn first_decoder(t: &Topic, first: &[u8], o: &TopicOptions) -> std::result::Result<Decoder, String> {
    if t.encoding != "cdr" {
        return Err(format!("topic `{}` is encoded as `{}`; this reader decodes ROS 2's cdr", t.name, t.encoding));
    }
    if rosmsg::is_supported(&t.type_name) {
        return Decoder::for_first(&t.name, &rosmsg::from_cdr(&t.type_name, None, first)?, o.joint.as_deref());
    }
    let def = if t.schema_encoding == "ros2msg" && !t.schema.is_empty() {
        let text = String::from_utf8(t.schema.clone()).map_err(|_| format!("topic `{}`: its ros2msg schema is not UTF-8", t.name))?;
        MsgDef::from_schema(&t.type_name, &text)
    } else if let Some(dir) = &o.msg_path {
        MsgDef::from_msg_path(&t.type_name, dir)
    } else {
        return Err(format!(
            "topic `{}` has type `{}`, which this reader has no struct for (it has {}) and the bag holds no definition of: name a folder of .msg files with msg_path=DIR",
            t.name,
            t.type_name,
            TYPES.join(", ")
        ));
    }
    .map_err(|e| format!("topic `{}`: {e}", t.name))?;
    if def.channel_names().is_empty() {
        return Err(format!("topic `{}`: type `{}` has no numeric field of fixed size", t.name, t.type_name));
    }
    Ok(Decoder::dynamic(def))
}

/// A bag's name in group ids: `run_N` as `runN` (the `vulpi` CSV run's), otherwise its name.
fn group_name(bag: &Path) -> String {
    let stem = if bag.is_dir() { bag.file_name() } else { bag.file_stem() };
    let stem = stem.map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    match stem.strip_prefix("run_") {
        Some(n) if !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()) => format!("run{n}"),
        _ => stem,
    }
}

/// Bags in a class folder, ordered by their trailing number, then by name.
fn bags_in(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut bags: Vec<PathBuf> = read_dir_sorted(dir)?.into_iter().filter(|p| is_bag(p)).collect();
    let number = |p: &PathBuf| {
        let s = p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let digits: String = s.chars().rev().take_while(char::is_ascii_digit).collect::<Vec<_>>().into_iter().rev().collect();
        digits.parse::<u64>().unwrap_or(u64::MAX)
    };
    bags.sort_by(|a, b| number(a).cmp(&number(b)).then_with(|| a.cmp(b)));
    if bags.is_empty() {
        return Err(DataError::format(dir, "no bags (rosbag2 folders, .mcap or .db3 files) in this class folder"));
    }
    Ok(bags)
}

/// Where a bag's windows get their class.
enum Labels {
    /// The class folder's index.
    Folder(usize),
    /// `labels=FILE.csv` rows of this bag: (start s, end s, class).
    Intervals(Vec<(f32, f32, usize)>),
    /// `label_topic=` messages of this bag: (time s, class), in time order.
    Topic(Vec<(f32, usize)>),
}

impl Labels {
    /// The class of a window spanning `[a, b]` seconds: the interval holding all of it, or the
    /// label topic's last message at or before `a` with none inside `(a, b]`.
    fn of(&self, a: f32, b: f32) -> Option<usize> {
        match self {
            Labels::Folder(c) => Some(*c),
            Labels::Intervals(iv) => iv.iter().find(|(s, e, _)| *s <= a && b <= *e).map(|x| x.2),
            Labels::Topic(msgs) => {
                let k = msgs.partition_point(|(t, _)| *t <= a);
                let (_, class) = *msgs.get(k.checked_sub(1)?)?;
                msgs[k..].iter().take_while(|(t, _)| *t <= b).all(|(_, c)| *c == class).then_some(class)
            }
        }
    }
}

#[derive(Deserialize)]
struct LabelRow {
    bag: String,
    start_s: f32,
    end_s: f32,
    label: String,
}

/// `labels=FILE.csv`: `bag,start_s,end_s,label` rows (seconds from the bag's first message on
/// the chosen clock), keyed by bag name.
fn read_label_file(path: &Path) -> Result<Vec<(usize, LabelRow)>> {
    let (file, _) = crate::io::open_regular(path, crate::io::MAX_TEXT_BYTES)?;
    let mut rdr = csv::ReaderBuilder::new().trim(csv::Trim::All).from_reader(std::io::BufReader::new(file));
    let mut rows = Vec::new();
    for (i, r) in rdr.deserialize::<LabelRow>().enumerate() {
        let line = i + 2;
        let r = r.map_err(|e| DataError::parse(path, line, format!("expected bag,start_s,end_s,label: {e}")))?;
        if !(r.start_s.is_finite() && r.end_s.is_finite() && r.start_s < r.end_s) {
            return Err(DataError::parse(path, line, format!("start_s {} and end_s {}: expected finite times with start < end", r.start_s, r.end_s)));
        }
        rows.push((line, r));
    }
    if rows.is_empty() {
        return Err(DataError::format(path, "no label rows (expected a header bag,start_s,end_s,label and one row per interval)"));
    }
    Ok(rows)
}

/// A bag's name as the label file names it: its folder, or its file without the extension.
fn bag_name(bag: &Path) -> String {
    let n = if bag.is_dir() { bag.file_name() } else { bag.file_stem() };
    n.map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()
}

/// `label_topic=`: the `std_msgs/msg/String` messages of a topic, placed by receive time (they
/// carry no header), relative to `t0_ns`.
fn label_messages(bag: &Bag, topic: &str, t0_ns: i64) -> Result<Vec<(f32, String)>> {
    let ti = bag
        .topics
        .iter()
        .position(|t| t.name == topic)
        .ok_or_else(|| DataError::format(&bag.file, format!("no label topic `{topic}` (the bag has: {})", topic_list(bag))))?;
    if bag.topics[ti].type_name != "std_msgs/msg/String" {
        return Err(DataError::format(
            &bag.file,
            format!("label topic `{topic}` has type `{}`, expected std_msgs/msg/String", bag.topics[ti].type_name),
        ));
    }
    let mut out: Vec<(f32, String)> = Vec::new();
    for (i, m) in bag.messages.iter().filter(|m| m.topic == ti).enumerate() {
        let label = rosmsg::text_from_cdr(&m.data).map_err(|e| DataError::format(&bag.file, format!("label topic `{topic}`, message {i}: {e}")))?;
        out.push((((m.receive_ns - t0_ns) as f64 / 1e9) as f32, label));
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(out)
}

/// The bags under `root` when labels come from a file or a topic: `root` itself, the bags in
/// it, or those in its sub-folders (then grouped under the sub-folder's name).
fn labelled_bags(root: &Path) -> Result<Vec<(PathBuf, String)>> {
    if is_bag(root) {
        return Ok(vec![(root.to_path_buf(), group_name(root))]);
    }
    let flat: Vec<PathBuf> = read_dir_sorted(root)?.into_iter().filter(|p| is_bag(p)).collect();
    if !flat.is_empty() {
        return Ok(bags_in(root)?.into_iter().map(|b| (b.clone(), group_name(&b))).collect());
    }
    let mut out = Vec::new();
    for sub in read_dir_sorted(root)?.into_iter().filter(|p| p.is_dir()) {
        let name = sub.file_name().unwrap_or_default().to_string_lossy().into_owned();
        out.extend(bags_in(&sub)?.into_iter().map(|b| (b.clone(), format!("{name}/{}", group_name(&b)))));
    }
    if out.is_empty() {
        return Err(DataError::format(root, "no bags (rosbag2 folders, .mcap or .db3 files) here or in its sub-folders"));
    }
    Ok(out)
}

/// The options of `rosbag:` besides the windows' (topics, clocks and labels; see the module docs).
pub(crate) const TOPIC_OPTIONS: [&str; 7] = ["topics", "names", "joint", "clock", "labels", "label_topic", "msg_path"];

/// Loads `rosbag:PATH` (see the module docs for the topics, clocks and options).
pub fn load(spec: &DataSpec) -> Result<Dataset> {
    spec.check_options(&super::load_options("rosbag"))?;
    let w = Windowing::from_spec(spec)?;
    let o = topic_options(spec)?;
    let root = &spec.path;
    let (label_file, label_topic) = (spec.option("labels"), spec.option("label_topic"));
    if label_file.is_some() && label_topic.is_some() {
        return Err(DataError::Spec { spec: spec.raw().into(), msg: "labels= and label_topic= both name the labels: choose one".into() });
    }
    // (bag, group prefix, class folder index) for every bag, and the class names.
    let (bags, mut class_names): (Vec<(PathBuf, String, Option<usize>)>, Vec<String>) = if label_file.is_some() || label_topic.is_some() {
        (labelled_bags(root)?.into_iter().map(|(b, g)| (b, g, None)).collect(), Vec::new())
    } else {
        if is_bag(root) {
            return Err(DataError::format(
                root,
                "a single bag has no class: name its labels (?labels=FILE.csv or ?label_topic=TOPIC), or put each class's bags in a sub-folder named after the class and load the folder above them",
            ));
        }
        let classes: Vec<PathBuf> = read_dir_sorted(root)?.into_iter().filter(|p| p.is_dir()).collect();
        if classes.is_empty() {
            return Err(DataError::format(root, "expected one sub-folder of bags per class (or ?labels=FILE.csv / ?label_topic=TOPIC)"));
        }
        let names: Vec<String> = classes.iter().map(|p| p.file_name().unwrap_or_default().to_string_lossy().into_owned()).collect();
        let mut bags = Vec::new();
        for (ci, (dir, class)) in classes.iter().zip(&names).enumerate() {
            bags.extend(bags_in(dir)?.into_iter().map(|b| (b.clone(), format!("{class}/{}", group_name(&b)), Some(ci))));
        }
        (bags, names)
    };
    let label_rows = match label_file {
        Some(f) => {
            let path = PathBuf::from(f);
            let rows = read_label_file(&path)?;
            // Every labelled bag must be there: a misspelt name would silently drop its windows.
            let names: Vec<String> = bags.iter().map(|(b, _, _)| bag_name(b)).collect();
            if let Some((line, r)) = rows.iter().find(|(_, r)| !names.contains(&r.bag)) {
                return Err(DataError::parse(&path, *line, format!("bag `{}` is not among the bags loaded ({})", r.bag, names.join(", "))));
            }
            let mut labels: Vec<String> = rows.iter().map(|(_, r)| r.label.clone()).collect();
            labels.sort();
            labels.dedup();
            class_names = labels;
            Some(rows)
        }
        None => None,
    };
    // Read every bag first: a label topic's classes are known only once all are read.
    let read: Vec<Bag> = bags.iter().map(|(b, _, _)| read_bag(b)).collect::<Result<_>>()?;
    let topics = choose_topics(&read[0], &o)?;
    let mut decoders = Vec::new();
    let mut runs = Vec::with_capacity(read.len());
    let mut topic_labels: Vec<Vec<(f32, String)>> = Vec::new();
    for bag in &read {
        let (series, clock_ns) = bag_series(bag, &topics, &o, &mut decoders)?;
        if let Some(t) = label_topic {
            let t0 = clock_ns[0] - (series[0].t[0] as f64 * 1e9).round() as i64;
            topic_labels.push(label_messages(bag, t, t0)?);
        }
        runs.push(series);
    }
    if label_topic.is_some() {
        let mut labels: Vec<String> = topic_labels.iter().flatten().map(|(_, l)| l.clone()).collect();
        labels.sort();
        labels.dedup();
        class_names = labels;
    }
    let mut samples = Vec::new();
    let mut dts: Vec<Vec<f32>> = vec![Vec::new(); topics.len() - 1];
    let mut clock_dts = Vec::new();
    for (k, ((path, group, folder), mut series)) in bags.iter().zip(runs).enumerate() {
        let class = |l: &str| class_names.iter().position(|c| c == l).unwrap_or(0);
        let labels = match (folder, &label_rows) {
            (Some(ci), _) => Labels::Folder(*ci),
            (None, Some(rows)) => {
                Labels::Intervals(rows.iter().filter(|(_, r)| r.bag == bag_name(path)).map(|(_, r)| (r.start_s, r.end_s, class(&r.label))).collect())
            }
            (None, None) => Labels::Topic(topic_labels[k].iter().map(|(t, l)| (*t, class(l))).collect()),
        };
        let clock = series.remove(0);
        clock_dts.push(windows::median_dt(&clock.t));
        for (d, s) in dts.iter_mut().zip(&series) {
            d.push(windows::median_dt(&s.t));
        }
        windows::cut_run(&w, spec, &clock, &series, &|a, b| labels.of(a, b), group, &mut samples)?;
    }
    let mut parts: Vec<Part> = topics
        .iter()
        .zip(&decoders)
        .map(|(t, d)| {
            let m = o.modality(t);
            Part { channel_names: d.channel_names().into_iter().map(|c| format!("{m}.{c}")).collect(), name: m }
        })
        .collect();
    let clock = parts.remove(0);
    Ok(windows::assemble("rosbag", samples, class_names, clock, parts, w.native, &mut clock_dts, &mut dts))
}

/// A bag as a robot streamed it, for replaying through a streaming classifier: the chosen
/// topics on the first one's clock (the others resampled onto it, as `rates=resampled` loads
/// them), each row's absolute stamp, and the bag's own topics and messages to copy out.
pub struct Replay {
    /// The bag read (its folder or file).
    pub bag: PathBuf,
    /// Names of the chosen topics' channels, in column order.
    pub channel_names: Vec<String>,
    /// Each row's time on the chosen clock (header stamp or receive time), ns since the epoch.
    pub stamps_ns: Vec<i64>,
    /// Rows × channels, row-major (raw values, not standardised).
    pub rows: Vec<f32>,
    /// The clock's median step, seconds.
    pub dt_s: f32,
    /// Every topic of the bag.
    pub topics: Vec<Topic>,
    /// Every message of the bag, in receive order.
    pub messages: Vec<Message>,
}

/// Every bag a `rosbag:` spec names (one bag, or a folder of class folders of bags, in the
/// loader's order), each as a [`Replay`]. The window options do not apply: a replay is the
/// whole recording, less the rows outside the span every topic covers (`span=`, as loading).
pub fn replay(spec: &DataSpec) -> Result<Vec<Replay>> {
    spec.check_options(&super::load_options("rosbag"))?;
    let w = Windowing::from_spec(spec)?;
    let o = topic_options(spec)?;
    let bags = bags_of(&spec.path)?;
    let mut topics: Option<Vec<String>> = None;
    let mut decoders = Vec::new();
    let mut out = Vec::new();
    for path in bags {
        let bag = read_bag(&path)?;
        let chosen = match &topics {
            Some(t) => t.clone(),
            None => topics.insert(choose_topics(&bag, &o)?).clone(),
        };
        let (mut series, mut stamps_ns) = bag_series(&bag, &chosen, &o, &mut decoders)?;
        let mut clock = series.remove(0);
        // The rows a window could be cut from, as the loader keeps them.
        let keep = windows::covered_rows(w.strict_span, &clock, &series)?;
        if keep != (0..clock.t.len()) {
            clock = clock.rows(keep.clone());
            stamps_ns = stamps_ns[keep].to_vec();
        }
        let rows = windows::merged(&clock, &series, w.hold).data;
        let channel_names = chosen
            .iter()
            .zip(&decoders)
            .flat_map(|(t, d)| {
                let m = o.modality(t);
                d.channel_names().into_iter().map(move |c| format!("{m}.{c}"))
            })
            .collect();
        let dt_s = windows::median_dt(&clock.t);
        out.push(Replay { bag: bag.file, channel_names, stamps_ns, rows, dt_s, topics: bag.topics, messages: bag.messages });
    }
    Ok(out)
}

/// The bags under `root`: `root` itself, or those of its class folders, in the loader's order.
fn bags_of(root: &Path) -> Result<Vec<PathBuf>> {
    if is_bag(root) {
        return Ok(vec![root.to_path_buf()]);
    }
    let mut all = Vec::new();
    for class in read_dir_sorted(root)?.into_iter().filter(|p| p.is_dir()) {
        all.extend(bags_in(&class)?);
    }
    if all.is_empty() {
        return Err(DataError::format(root, "expected a bag, or one sub-folder of bags per class"));
    }
    Ok(all)
}

/// A bag as it was recorded, for playing back onto live topics (`touchstone ros2 play`).
pub struct Recording {
    /// The bag's storage file (the first, for a split bag).
    pub bag: PathBuf,
    /// Every topic of the bag.
    pub topics: Vec<Topic>,
    /// Every message, in receive order.
    pub messages: Vec<Message>,
}

/// Every bag `spec` names (one bag, or a folder of class folders of bags, in the loader's
/// order), as recorded. No topic option applies: every message is kept.
pub fn recordings(spec: &DataSpec) -> Result<Vec<Recording>> {
    spec.check_options(&[])?;
    bags_of(&spec.path)?
        .iter()
        .map(|p| {
            let mut bag = read_bag(p)?;
            bag.messages.sort_by_key(|m| m.receive_ns);
            Ok(Recording { bag: bag.file, topics: bag.topics, messages: bag.messages })
        })
        .collect()
}
