//! `touchstone ros2 play rosbag:PATH`: a bag's messages published on their topics with their
//! recorded types, at the recorded pace, as `ros2 bag play` does. Each message goes out as the
//! CDR bytes the bag holds (header stamps and every field as recorded), so any type plays,
//! decodable or not.

use crate::dds::{self, DdsOptions};
use anyhow::{anyhow, bail, Context as _, Result};
use ros2_client::Publisher;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};
use touchstone_data::formats::rosbag;
use touchstone_data::spec::DataSpec;

/// `touchstone ros2 play`'s options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, clap::Args)]
pub struct PlayOptions {
    /// The bag: `rosbag:PATH` (a bag folder or file, or a folder of class folders of bags,
    /// played one after another).
    pub input: String,
    /// Speed: 2 plays twice as fast as recorded, 0 as fast as possible.
    #[arg(long, default_value_t = 1.0)]
    pub rate: f64,
    /// Only these topics (default: every topic of the bag).
    #[arg(long, value_delimiter = ',')]
    pub topics: Option<Vec<String>>,
    /// Wait up to this many seconds for a subscriber on every topic played (with --topics) or on
    /// any (without) before the first message, so that a node started first misses nothing.
    #[arg(long, default_value_t = 5.0)]
    pub wait_for_subscribers: f64,
    /// The DDS domain and discovery range.
    #[command(flatten)]
    pub dds: DdsOptions,
}

impl Default for PlayOptions {
    fn default() -> Self {
        PlayOptions { input: String::new(), rate: 1.0, topics: None, wait_for_subscribers: 5.0, dds: DdsOptions::default() }
    }
}

/// What a play did, printed as one JSON line.
#[derive(Debug, Clone, Serialize)]
pub struct PlaySummary {
    /// Bags played.
    pub bags: usize,
    /// Messages published, by topic.
    pub published: BTreeMap<String, u64>,
    /// Seconds from the first message to the last.
    pub seconds: f64,
    /// Whether every waited-for topic had a subscriber before the first message.
    pub subscribers_found: bool,
    /// Why it stopped early (`signal`), if it did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stopped: Option<String>,
}

/// A message's CDR body as recorded, published byte for byte: serialised as a tuple of bytes
/// (no length, alignment 1), so the DDS writer's CDR stream after its own encapsulation header
/// is exactly the recorded body, whose field alignment is relative to that same point.
struct RawCdr(Vec<u8>);

impl Serialize for RawCdr {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::SerializeTuple;
        let mut t = s.serialize_tuple(self.0.len())?;
        for b in &self.0 {
            t.serialize_element(b)?;
        }
        t.end()
    }
}

/// The recorded body of a little-endian CDR message (what ROS 2 writes on every platform it
/// runs on); the writer's encapsulation header says little-endian.
fn body(data: &[u8], topic: &str) -> Result<Vec<u8>> {
    match data {
        [0, 1, _, _, rest @ ..] => Ok(rest.to_vec()),
        [_, k, _, _, ..] => {
            bail!("topic `{topic}`: a message is CDR of encapsulation kind {k}; play publishes little-endian CDR (kind 1) as recorded")
        }
        _ => bail!("topic `{topic}`: a message of {} bytes is shorter than its CDR header", data.len()),
    }
}

/// Plays the bags `o.input` names.
pub fn run(o: &PlayOptions) -> Result<PlaySummary> {
    if !(o.rate >= 0.0 && o.rate.is_finite()) {
        bail!("--rate {}: expected a speed ≥ 0 (0: as fast as possible)", o.rate);
    }
    let spec = DataSpec::parse(&o.input)?;
    if spec.format != "rosbag" {
        bail!("{}: play reads rosbag:PATH", o.input);
    }
    let bags = rosbag::recordings(&spec)?;
    let stop = dds::stop_flag()?;
    let context = o.dds.context()?;
    let mut node = dds::node(&context, "play")?;
    let qos = dds::reliable_qos(100);
    let mut publishers: BTreeMap<String, Publisher<RawCdr>> = BTreeMap::new();
    for bag in &bags {
        for t in &bag.topics {
            if o.topics.as_ref().is_some_and(|w| !w.contains(&t.name)) || publishers.contains_key(&t.name) {
                continue;
            }
            if t.encoding != "cdr" {
                bail!("{}: topic `{}` is encoded as `{}`; play publishes ROS 2's cdr", bag.bag.display(), t.name, t.encoding);
            }
            let topic = node
                .create_topic(&dds::topic_name(&t.name)?, dds::message_type(&t.type_name)?, &qos)
                .map_err(|e| anyhow!("topic `{}`: {e:?}", t.name))?;
            let p = node.create_publisher::<RawCdr>(&topic, Some(qos.clone())).map_err(|e| anyhow!("publishing on `{}`: {e:?}", t.name))?;
            publishers.insert(t.name.clone(), p);
        }
    }
    if let Some(want) = &o.topics {
        if let Some(t) = want.iter().find(|t| !publishers.contains_key(*t)) {
            bail!(
                "{}: no topic `{t}` in the bag (it has: {})",
                o.input,
                bags[0].topics.iter().map(|t| t.name.as_str()).collect::<Vec<_>>().join(", ")
            );
        }
    }
    // Wait for subscribers, then a moment more: the subscriber must also have matched us.
    let waited = Instant::now();
    let found = loop {
        let counts: Vec<usize> = publishers.keys().map(|t| node.subscription_count(t)).collect();
        let ok = if o.topics.is_some() { counts.iter().all(|&n| n > 0) } else { counts.iter().any(|&n| n > 0) };
        if ok || waited.elapsed().as_secs_f64() >= o.wait_for_subscribers || stop.load(Ordering::Relaxed) {
            break ok;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    if found {
        std::thread::sleep(Duration::from_millis(500));
    }
    let mut published: BTreeMap<String, u64> = publishers.keys().map(|t| (t.clone(), 0)).collect();
    let started = Instant::now();
    let mut stopped = None;
    'bags: for bag in &bags {
        let Some(first) = bag.messages.first() else { continue };
        let (t0, wall0) = (first.receive_ns, Instant::now());
        for m in &bag.messages {
            let topic = &bag.topics[m.topic].name;
            let Some(p) = publishers.get(topic) else { continue };
            if stop.load(Ordering::Relaxed) {
                stopped = Some("signal".to_string());
                break 'bags;
            }
            if o.rate > 0.0 {
                let due = wall0 + Duration::from_secs_f64((m.receive_ns - t0).max(0) as f64 / 1e9 / o.rate);
                let now = Instant::now();
                if due > now {
                    std::thread::sleep(due - now);
                }
            }
            let raw = RawCdr(body(&m.data, topic).with_context(|| bag.bag.display().to_string())?);
            // A full reliable send window waits (100 ms at most), then retries: nothing is skipped.
            let mut msg = raw;
            loop {
                match p.publish(msg) {
                    Ok(()) => break,
                    Err(ros2_client::WriteError::WouldBlock { data }) => msg = data,
                    Err(e) => bail!("publishing on `{topic}`: {}", dds::write_error(e)),
                }
                if stop.load(Ordering::Relaxed) {
                    stopped = Some("signal".to_string());
                    break 'bags;
                }
            }
            *published.get_mut(topic).expect("a publisher's topic") += 1;
        }
    }
    let seconds = started.elapsed().as_secs_f64();
    // Reliable writers: let the last messages be acknowledged before the participant goes.
    std::thread::sleep(Duration::from_millis(300));
    Ok(PlaySummary { bags: bags.len(), published, seconds, subscribers_found: found, stopped })
}
