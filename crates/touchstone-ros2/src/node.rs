//! `touchstone ros2 node`: a trained model on live topics. It subscribes to the model's input
//! topics, puts them onto the first one's clock as the offline loader does ([`crate::live`]),
//! classifies every `--stride` clock messages on the fast path, and publishes each prediction on
//! `/touchstone/prediction` and a heartbeat on `/touchstone/status` (both `std_msgs/msg/String`
//! holding JSON).
//!
//! A topic that goes silent (no message for 10 of its intervals, and at least 0.5 s; or none
//! 0.5 s after the start) is listed in the status's `stale`, and the node pauses: clock rows
//! past the silent topic's last message (and its one-interval hold, as offline at a
//! recording's end) are dropped, so no window is classified until it speaks again and a whole
//! window of fresh rows has arrived — a window never spans the gap, as none spans two bags
//! offline. A jump of the clock's stamps (backwards, or forward by more than 1 s: another
//! recording) starts the window over the same way. A silent clock topic means no rows at all.

use crate::dds::{self, DdsOptions, QosChoice};
use crate::live::{ClockRow, Refused, Resampler, Row};
use anyhow::{anyhow, bail, Context as _, Result};
use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token};
use ros2_client::{Publisher, Subscription};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};
use touchstone_data::formats::msgdef::MsgDef;
use touchstone_data::formats::rosbag::{self, TopicOptions};
use touchstone_data::formats::rosmsg::{self, Decoder, MessageSeed, RosMessage};
use touchstone_data::spec::DataSpec;
use touchstone_eval::replay::{training_stride, WindowPrediction};
use touchstone_models::infer::WindowClassifier;
use touchstone_models::AnyModel;

/// The prediction topic (contract), as the MCAP replay names its channel.
pub const PREDICTION_TOPIC: &str = touchstone_eval::replay::TOPIC;
/// The heartbeat topic (contract).
pub const STATUS_TOPIC: &str = "/touchstone/status";

/// `touchstone ros2 node`'s options.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, clap::Args)]
pub struct NodeOptions {
    /// The model folder (`touchstone train --out DIR`).
    #[arg(long)]
    pub model: PathBuf,
    /// Input topics, the clock first (default: the `topics=` of the model's `rosbag:` data spec).
    #[arg(long, value_delimiter = ',')]
    pub topics: Option<Vec<String>>,
    /// Modality names, `TOPIC:NAME,...` (default: the data spec's `names=`).
    #[arg(long)]
    pub names: Option<String>,
    /// The `JointState` fields read, e.g. `velocity,effort` (default: the data spec's `joint=`).
    #[arg(long)]
    pub joint: Option<String>,
    /// Clock messages between classified windows (default: the training data's stride).
    #[arg(long)]
    pub stride: Option<usize>,
    /// `.msg` files (`DIR/package/msg/Type.msg`) of input types the node has no struct for; the
    /// type's name comes from the topic's publisher (default: the data spec's `msg_path=`).
    #[arg(long, value_name = "DIR")]
    pub msg_path: Option<PathBuf>,
    /// The DDS domain and discovery range.
    #[command(flatten)]
    pub dds: DdsOptions,
    /// The input topics' QoS (outputs are reliable).
    #[arg(long, value_enum, default_value_t)]
    pub qos: QosChoice,
    /// Stop after this many seconds.
    #[arg(long)]
    pub max_seconds: Option<f64>,
    /// Stop after this many predictions.
    #[arg(long)]
    pub max_predictions: Option<usize>,
    /// Publish the most probable known class even above the model's novelty threshold (else the
    /// class is `unknown`).
    #[arg(long)]
    pub no_unknown: bool,
    /// Judge the novelty score smoothed over the last N windows of the training stride (up to 600;
    /// default 10; the model's own threshold), or 1 for each window alone.
    #[arg(long, value_name = "N")]
    pub novelty_window: Option<usize>,
}

/// One prediction as the node publishes it: the replay's message plus when the window's last
/// clock message arrived and when the prediction was published (wall clock, ns).
#[derive(Debug, Clone, Serialize)]
pub struct LivePrediction {
    /// The window's prediction (the MCAP replay's fields).
    #[serde(flatten)]
    pub window: WindowPrediction,
    /// When the window's last clock message arrived at the node.
    pub received_ns: i64,
    /// When the prediction was published.
    pub published_ns: i64,
}

/// Counts per input topic.
#[derive(Debug, Clone, Default, Serialize)]
pub struct TopicCounts {
    /// Messages taken from the topic.
    pub received: u64,
    /// Messages the publisher sent that never arrived (gaps in its sequence numbers).
    pub dropped: u64,
    /// Messages refused (not decodable, or a stamp that does not increase).
    pub refused: u64,
}

/// The heartbeat on `/touchstone/status`, once a second; the last one is also what the command
/// prints when it stops.
#[derive(Debug, Clone, Serialize)]
pub struct Status {
    /// The model's name.
    pub model: String,
    /// Seconds since the node started.
    pub uptime_s: f64,
    /// Windows classified in the last second.
    pub windows_per_s: f64,
    /// Windows classified since the start.
    pub predictions: u64,
    /// Counts per input topic.
    pub topics: BTreeMap<String, TopicCounts>,
    /// Input topics silent for too long.
    pub stale: Vec<String>,
    /// No window is classified now (a topic is stale, or too few rows since a gap).
    pub paused: bool,
    /// Clock rows dropped: outside the span the other topics cover, or in a gap.
    pub dropped_rows: usize,
    /// Clock steps between classified windows.
    pub stride: Option<usize>,
    /// Predictions that could not be published (a subscriber that stopped acknowledging).
    pub unpublished: u64,
    /// The last publish failure, in words.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub publish_error: Option<String>,
    /// Why the node stopped (in the last status only): `max-seconds`, `max-predictions`, `signal`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stopped: Option<String>,
}

/// A message taken from an input topic. `ros2-client` registers a subscription with the event
/// poll only for a type that deserialises by itself, but a message's type is known only from its
/// topic: messages are taken with [`LiveSeed`], and the type-less path is never taken.
struct Live(RosMessage);

impl<'de> Deserialize<'de> for Live {
    fn deserialize<D: serde::Deserializer<'de>>(_: D) -> std::result::Result<Live, D::Error> {
        Err(serde::de::Error::custom("a live message is read with its topic's type (LiveSeed)"))
    }
}

/// Reads a [`Live`] message of the topic's type (and definition, for a type known by it).
#[derive(Clone, Copy)]
struct LiveSeed<'a>(&'a str, Option<&'a MsgDef>);

impl<'de> serde::de::DeserializeSeed<'de> for LiveSeed<'_> {
    type Value = Live;
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> std::result::Result<Live, D::Error> {
        MessageSeed { type_name: self.0, def: self.1 }.deserialize(d).map(Live)
    }
}

/// An input topic: its subscription, type, decoder (fixed by its first message) and counts.
struct Input {
    topic: String,
    type_name: String,
    /// The model's channels of this topic, without the modality.
    want: Vec<String>,
    sub: Subscription<Live>,
    decoder: Option<Decoder>,
    last_seq: Option<i64>,
    last_arrival: Option<Instant>,
    /// Recent arrival intervals (the staleness limit).
    interval: Option<Duration>,
    stale: bool,
    counts: TopicCounts,
}

/// The model's inputs: topics (clock first), their channels, and the options to read them with.
struct Plan {
    topics: Vec<String>,
    channels: Vec<Vec<String>>,
    options: TopicOptions,
}

/// The topics and channel split the node reads, from the model's data spec and the flags.
fn plan(model: &AnyModel, o: &NodeOptions) -> Result<Plan> {
    if let Some(st) = model.deep().and_then(|m| m.manifest.streams.first()) {
        bail!("{} also reads `{}` at its own rate (a multi-rate fusion model): the live node resamples every topic onto one clock, so it serves single-clock models only", model.name(), st.stream.name);
    }
    let data_spec = model.data_spec();
    // The flags override the training spec's topic options, and the loader's own parser reads
    // them all (one syntax and one set of errors for `rosbag:` specs and the node).
    let mut spec =
        DataSpec::parse(data_spec).ok().filter(|s| s.format == "rosbag").unwrap_or_else(|| DataSpec::parse("rosbag:-").expect("a valid spec"));
    let flags = [
        ("topics", o.topics.as_ref().map(|t| t.join(","))),
        ("names", o.names.clone()),
        ("joint", o.joint.clone()),
        ("msg_path", o.msg_path.as_ref().map(|p| p.display().to_string())),
    ];
    for (key, value) in flags {
        if let Some(v) = value {
            spec.options.insert(key.to_string(), v);
        }
    }
    let options = rosbag::topic_options(&spec).with_context(|| format!("the topic options (the model's data spec `{data_spec}` and the flags)"))?;
    let Some(topics) = options.topics.clone() else {
        bail!(
            "{}: name the input topics with --topics T1,T2,... (the model's data spec `{data_spec}` does not name them with topics=)",
            model.name()
        );
    };
    // Split the model's channels by modality, in topic order.
    let mut channels = Vec::new();
    let mut rest: &[String] = model.channel_names();
    for t in &topics {
        let prefix = format!("{}.", options.modality(t));
        let n = rest.iter().take_while(|c| c.starts_with(&prefix)).count();
        if n == 0 {
            bail!(
                "topic `{t}` is modality `{}`, but the model's next channels are [{}] (its channels: {}); name the modalities with --names TOPIC:NAME",
                options.modality(t),
                rest.iter().take(3).cloned().collect::<Vec<_>>().join(", "),
                model.channel_names().join(", ")
            );
        }
        channels.push(rest[..n].iter().map(|c| c[prefix.len()..].to_string()).collect());
        rest = &rest[n..];
    }
    if !rest.is_empty() {
        bail!("the model also reads [{}], which no topic of --topics {} gives", rest.join(", "), topics.join(","));
    }
    Ok(Plan { topics, channels, options })
}

/// Runs the node until `--max-seconds`, `--max-predictions`, SIGINT or SIGTERM; returns the last
/// status.
pub fn run(o: &NodeOptions) -> Result<Status> {
    let mut model = AnyModel::load(&o.model).with_context(|| format!("loading the model {}", o.model.display()))?;
    model.call_unknown(!o.no_unknown);
    let plan = plan(&model, o)?;
    let mut window = WindowClassifier::with_novelty_window(&model, o.novelty_window, "--novelty-window")
        .with_context(|| format!("model {}", o.model.display()))?;
    let stop = dds::stop_flag()?;
    let started = Instant::now();
    let deadline = o.max_seconds.map(|s| started + Duration::from_secs_f64(s.max(0.0)));
    let context = o.dds.context()?;
    let mut node = dds::node(&context, "node")?;
    let mut inputs = Vec::new();
    for (topic, want) in plan.topics.iter().zip(&plan.channels) {
        let (type_name, decoder) = input_type(&context, topic, want, &plan.options, deadline, &stop)?;
        let t = node
            .create_topic(&dds::topic_name(topic)?, dds::message_type(&type_name)?, &o.qos.profile())
            .map_err(|e| anyhow!("topic `{topic}`: {e:?}"))?;
        let sub = node.create_subscription::<Live>(&t, Some(o.qos.profile())).map_err(|e| anyhow!("subscribing to `{topic}`: {e:?}"))?;
        inputs.push(Input {
            topic: topic.clone(),
            type_name,
            want: want.clone(),
            sub,
            decoder,
            last_seq: None,
            last_arrival: None,
            interval: None,
            stale: false,
            counts: TopicCounts::default(),
        });
    }
    let string = dds::message_type("std_msgs/msg/String")?;
    let out_qos = dds::reliable_qos(100);
    let pt = node.create_topic(&dds::topic_name(PREDICTION_TOPIC)?, string.clone(), &out_qos).map_err(|e| anyhow!("{PREDICTION_TOPIC}: {e:?}"))?;
    let predictions: Publisher<String> = node.create_publisher(&pt, Some(out_qos.clone())).map_err(|e| anyhow!("{PREDICTION_TOPIC}: {e:?}"))?;
    let st = node.create_topic(&dds::topic_name(STATUS_TOPIC)?, string, &out_qos).map_err(|e| anyhow!("{STATUS_TOPIC}: {e:?}"))?;
    let status_pub: Publisher<String> = node.create_publisher(&st, Some(dds::reliable_qos(10))).map_err(|e| anyhow!("{STATUS_TOPIC}: {e:?}"))?;

    let mut poll = Poll::new().context("creating the event poll")?;
    for (k, input) in inputs.iter_mut().enumerate() {
        poll.registry().register(&mut input.sub, Token(k), Interest::READABLE).context("registering a subscription")?;
    }
    let mut events = Events::with_capacity(64);

    let widths: Vec<usize> = plan.channels.iter().map(Vec::len).collect();
    let mut resampler = Resampler::new(widths[0], &widths[1..], plan.options.hold);
    let mut next_status = started + Duration::from_secs(1);
    let mut stride = o.stride.map(|s| s.max(1));
    let mut early: Vec<Row> = Vec::new();
    let (mut since, mut last_stamp): (usize, Option<i64>) = (0, None);
    let (mut total, mut in_second) = (0u64, 0u64);
    let (mut unpublished, mut last_publish_error): (u64, Option<String>) = (0, None);
    let mut rows: Vec<Row> = Vec::new();
    let stopped;
    loop {
        if stop.load(Ordering::Relaxed) {
            stopped = "signal";
            break;
        }
        if deadline.is_some_and(|d| Instant::now() >= d) {
            stopped = "max-seconds";
            break;
        }
        if o.max_predictions.is_some_and(|n| total >= n as u64) {
            stopped = "max-predictions";
            break;
        }
        let wait = next_status.saturating_duration_since(Instant::now()).min(Duration::from_millis(50));
        if let Err(e) = poll.poll(&mut events, Some(wait)) {
            if e.kind() != std::io::ErrorKind::Interrupted {
                return Err(e).context("waiting for messages");
            }
        }
        // Edge-triggered: take everything that has arrived on every topic.
        for k in 0..inputs.len() {
            take_all(&mut inputs[k], k, &plan.options, &mut resampler)?;
        }
        // Staleness: an input silent for 10 of its intervals (at least 0.5 s), or never heard
        // 0.5 s after the start.
        let now = Instant::now();
        for (k, input) in inputs.iter_mut().enumerate() {
            let limit = input.interval.map_or(Duration::from_millis(500), |i| (i * 10).max(Duration::from_millis(500)));
            let stale = now.duration_since(input.last_arrival.unwrap_or(started)) > limit;
            if stale != input.stale {
                input.stale = stale;
                if k > 0 {
                    resampler.set_stale(k - 1, stale);
                }
            }
        }
        resampler.ready(&mut rows);
        // The stride needs the clock's interval: the first ten rows wait for it.
        if stride.is_none() {
            early.append(&mut rows);
            if early.len() >= 10 {
                let mut dt: Vec<i64> = early.windows(2).map(|w| w[1].stamp_ns - w[0].stamp_ns).collect();
                dt.sort_unstable();
                stride = Some(training_stride(&model, dt[dt.len() / 2] as f32 / 1e9));
                rows = std::mem::take(&mut early);
            }
        }
        for row in rows.drain(..) {
            let Some(stride) = stride else { break };
            // Rows dropped before this one (a silent topic), or a jump of the clock: no window
            // spans the gap.
            let jump = last_stamp.is_some_and(|prev| row.stamp_ns <= prev || row.stamp_ns - prev > 1_000_000_000);
            if row.after_gap || jump {
                window.reset();
                since = 0;
            }
            last_stamp = Some(row.stamp_ns);
            let full = window.push(&row.values).with_context(|| format!("the row stamped {} ns", row.stamp_ns))?;
            since += 1;
            if full && since >= stride {
                since = 0;
                let p = WindowPrediction::classify(&mut window, &model, row.stamp_ns)?;
                let msg = LivePrediction { window: p, received_ns: row.received_ns, published_ns: dds::wall_ns() };
                // A subscriber that stops acknowledging (a full reliable send window for 100 ms)
                // costs that prediction, counted in the status, never the node.
                match predictions.publish(serde_json::to_string(&msg)?) {
                    Ok(()) => {}
                    Err(e) => {
                        unpublished += 1;
                        last_publish_error = Some(dds::write_error(e));
                    }
                }
                total += 1;
                in_second += 1;
                if o.max_predictions.is_some_and(|n| total >= n as u64) {
                    break;
                }
            }
        }
        if Instant::now() >= next_status {
            check_types(&context, &inputs)?;
            let mut s = status(&model, &inputs, &resampler, started, in_second, total, stride, None);
            (s.unpublished, s.publish_error) = (unpublished, last_publish_error.clone());
            // The heartbeat is best kept: a full send window drops it, not the node.
            let _ = status_pub.publish(serde_json::to_string(&s)?);
            in_second = 0;
            next_status += Duration::from_secs(1);
        }
    }
    let mut s = status(&model, &inputs, &resampler, started, in_second, total, stride, Some(stopped.to_string()));
    (s.unpublished, s.publish_error) = (unpublished, last_publish_error);
    let _ = status_pub.publish(serde_json::to_string(&s)?);
    // Reliable outputs: give the last predictions a moment to be acknowledged before the
    // participant goes.
    std::thread::sleep(Duration::from_millis(200));
    Ok(s)
}

/// The type an input topic is read as: the built-in type its channels are, or — for a type the
/// node has no struct for — the type its publisher announces, read from `.msg` files under
/// `msg_path` (then its decoder too).
fn input_type(
    context: &ros2_client::Context,
    topic: &str,
    want: &[String],
    options: &TopicOptions,
    deadline: Option<Instant>,
    stop: &std::sync::atomic::AtomicBool,
) -> Result<(String, Option<Decoder>)> {
    if let Some(t) = rosmsg::type_for_channels(want) {
        return Ok((t.to_string(), None));
    }
    let Some(dir) = &options.msg_path else {
        bail!(
            "topic `{topic}`: the model's channels [{}] are of no type the node has a struct for ({}): give --msg-path DIR with the type's .msg files",
            want.join(", "),
            rosmsg::TYPES.join(", ")
        );
    };
    // The publisher's type, from discovery (as `ros2 topic echo` learns it).
    let until = deadline.unwrap_or_else(|| Instant::now() + Duration::from_secs(30));
    let dds_topic = dds::dds_topic(topic);
    let type_name = loop {
        if let Some((_, t)) = dds::writer_types(context).into_iter().find(|(n, _)| *n == dds_topic) {
            break t;
        }
        if Instant::now() >= until || stop.load(Ordering::Relaxed) {
            bail!("topic `{topic}`: no publisher appeared, so its type is unknown (the model's channels are of no built-in type)");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let def = MsgDef::from_msg_path(&type_name, dir).map_err(|e| anyhow!("topic `{topic}`: {e}"))?;
    if def.channel_names() != want {
        bail!("topic `{topic}`: its type `{type_name}` gives channels [{}], the model reads [{}]", def.channel_names().join(", "), want.join(", "));
    }
    if options.header_clock && !def.has_header() {
        bail!("topic `{topic}`: type `{type_name}` has no std_msgs/Header header to take the time from (the model was trained with clock=header)");
    }
    Ok((type_name, Some(Decoder::dynamic(def))))
}

/// Takes every message waiting on input `k` into the resampler.
fn take_all(input: &mut Input, k: usize, options: &TopicOptions, resampler: &mut Resampler) -> Result<()> {
    loop {
        let taken = input.sub.take_seed(LiveSeed(&input.type_name, input.decoder.as_ref().and_then(Decoder::definition)));
        let (msg, info) = match taken {
            Ok(Some((Live(m), info))) => (m, info),
            Ok(None) => return Ok(()),
            Err(_) => {
                input.counts.refused += 1;
                continue;
            }
        };
        let received_ns = dds::wall_ns();
        let now = Instant::now();
        if let Some(prev) = input.last_arrival {
            let d = now.duration_since(prev);
            // A smoothed interval: one burst does not make the limit tiny.
            input.interval = Some(input.interval.map_or(d, |i| (i * 7 + d) / 8));
        }
        input.last_arrival = Some(now);
        input.counts.received += 1;
        let seq = info.sequence_number();
        if let Some(prev) = input.last_seq {
            if seq > prev + 1 {
                input.counts.dropped += (seq - prev - 1) as u64;
            }
        }
        input.last_seq = Some(seq);
        if input.decoder.is_none() {
            let d = Decoder::for_first(&input.topic, &msg, options.joint.as_deref()).map_err(|e| anyhow!(e))?;
            if d.channel_names() != input.want {
                bail!(
                    "topic `{}`: its {} messages give channels [{}], the model reads [{}]",
                    input.topic,
                    input.type_name,
                    d.channel_names().join(", "),
                    input.want.join(", ")
                );
            }
            input.decoder = Some(d);
        }
        let decoded = input.decoder.as_ref().expect("set above").decode(&msg);
        let Ok((stamp, values)) = decoded else {
            input.counts.refused += 1;
            continue;
        };
        let stamp_ns = if options.header_clock { stamp } else { received_ns };
        let values: Vec<f32> = values.into_iter().map(|x| x as f32).collect();
        if values.iter().any(|v| !v.is_finite()) {
            input.counts.refused += 1;
            continue;
        }
        let pushed =
            if k == 0 { resampler.push_clock(ClockRow { stamp_ns, received_ns, values }) } else { resampler.push_other(k - 1, stamp_ns, values) };
        match pushed {
            Ok(()) => {}
            // A recording played again from its start: begin anew.
            Err(Refused::NotIncreasing { .. }) if k == 0 => {
                resampler.reset();
                input.counts.refused += 1;
            }
            Err(_) => input.counts.refused += 1,
        }
    }
}

/// A publisher of another type on an input topic is an error naming the topic and both types.
fn check_types(context: &ros2_client::Context, inputs: &[Input]) -> Result<()> {
    for (dds_topic, ros_type) in dds::writer_types(context) {
        if let Some(i) = inputs.iter().find(|i| dds::dds_topic(&i.topic) == dds_topic) {
            if ros_type != canonical_type(&i.type_name) {
                bail!("topic `{}` carries `{ros_type}` (a publisher of that type is on it); the model reads it as `{}`", i.topic, i.type_name);
            }
        }
    }
    Ok(())
}

/// `package/msg/Type` (discovery's form) of `package/msg/Type` or `package/Type`.
fn canonical_type(t: &str) -> String {
    match t.split('/').collect::<Vec<_>>()[..] {
        [p, n] => format!("{p}/msg/{n}"),
        _ => t.to_string(),
    }
}

fn status(
    model: &AnyModel,
    inputs: &[Input],
    resampler: &Resampler,
    started: Instant,
    in_second: u64,
    total: u64,
    stride: Option<usize>,
    stopped: Option<String>,
) -> Status {
    let stale: Vec<String> = inputs.iter().filter(|i| i.stale).map(|i| i.topic.clone()).collect();
    Status {
        model: model.name().to_string(),
        uptime_s: started.elapsed().as_secs_f64(),
        windows_per_s: in_second as f64,
        predictions: total,
        topics: inputs.iter().map(|i| (i.topic.clone(), i.counts.clone())).collect(),
        paused: !stale.is_empty(),
        stale,
        dropped_rows: resampler.dropped_rows,
        stride,
        unpublished: 0,
        publish_error: None,
        stopped,
    }
}
