//! `touchstone ros2 echo TOPIC`: a `std_msgs/msg/String` topic's messages, each written as one
//! JSON line with `echo_received_ns` (wall clock, ns, when it arrived) added — a message whose
//! text is a JSON object gets the field beside its own, any other text becomes `{"data": ...}`.

use crate::dds::{self, DdsOptions, QosChoice};
use anyhow::{anyhow, bail, Context as _, Result};
use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// `touchstone ros2 echo`'s options.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, clap::Args)]
pub struct EchoOptions {
    /// The topic (`std_msgs/msg/String`), e.g. /touchstone/prediction.
    pub topic: String,
    /// Stop after this many messages.
    #[arg(long)]
    pub count: Option<usize>,
    /// Stop after this many seconds.
    #[arg(long)]
    pub timeout: Option<f64>,
    /// Write the lines to this file (written whole when echo stops) instead of stdout.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The subscription's QoS (the node's outputs are reliable).
    #[arg(long, value_enum, default_value = "reliable")]
    pub qos: QosChoice,
    /// The DDS domain and discovery range.
    #[command(flatten)]
    pub dds: DdsOptions,
}

/// What an echo did.
#[derive(Debug, Clone, Serialize)]
pub struct EchoSummary {
    /// The topic.
    pub topic: String,
    /// Messages written.
    pub messages: usize,
    /// Why it stopped: `count`, `timeout` or `signal`.
    pub stopped: String,
}

/// One message's line: its JSON object with `echo_received_ns` added.
fn line(text: &str, received_ns: i64) -> String {
    let mut v = match serde_json::from_str::<serde_json::Value>(text) {
        Ok(serde_json::Value::Object(m)) => m,
        _ => {
            let mut m = serde_json::Map::new();
            m.insert("data".into(), serde_json::Value::String(text.to_string()));
            m
        }
    };
    v.insert("echo_received_ns".into(), received_ns.into());
    serde_json::Value::Object(v).to_string()
}

/// Echoes `o.topic` until `--count`, `--timeout`, SIGINT or SIGTERM.
pub fn run(o: &EchoOptions) -> Result<EchoSummary> {
    if o.count.is_none() && o.timeout.is_none() && o.out.is_some() {
        bail!("--out: give --count or --timeout too, so that echo stops and writes the file");
    }
    let stop = dds::stop_flag()?;
    let context = o.dds.context()?;
    let mut node = dds::node(&context, "echo")?;
    // Reliable with a deep history: a burst of predictions waits in the reader, not lost.
    let qos = match o.qos {
        QosChoice::Reliable => dds::reliable_qos(1000),
        QosChoice::Sensor => o.qos.profile(),
    };
    let topic = node
        .create_topic(&dds::topic_name(&o.topic)?, dds::message_type("std_msgs/msg/String")?, &qos)
        .map_err(|e| anyhow!("topic `{}`: {e:?}", o.topic))?;
    let mut sub = node.create_subscription::<String>(&topic, Some(qos)).map_err(|e| anyhow!("subscribing to `{}`: {e:?}", o.topic))?;
    let mut poll = Poll::new().context("creating the event poll")?;
    poll.registry().register(&mut sub, Token(0), Interest::READABLE).context("registering the subscription")?;
    let mut events = Events::with_capacity(8);
    let deadline = o.timeout.map(|s| Instant::now() + Duration::from_secs_f64(s.max(0.0)));
    // Lines kept for --out (written whole at the end); without it each goes to stdout at once.
    let mut lines: Vec<String> = Vec::new();
    let mut count = 0usize;
    let stdout = std::io::stdout();
    let stopped = 'run: loop {
        if stop.load(Ordering::Relaxed) {
            break "signal";
        }
        if deadline.is_some_and(|d| Instant::now() >= d) {
            break "timeout";
        }
        let _ = poll.poll(&mut events, Some(Duration::from_millis(50)));
        loop {
            match sub.take() {
                Ok(Some((text, _))) => {
                    let l = line(&text, dds::wall_ns());
                    count += 1;
                    if o.out.is_some() {
                        lines.push(l);
                    } else {
                        let mut w = stdout.lock();
                        writeln!(w, "{l}")?;
                        w.flush()?;
                    }
                    if o.count.is_some_and(|n| count >= n) {
                        break 'run "count";
                    }
                }
                Ok(None) => break,
                Err(e) => bail!("reading `{}`: {e:?} (is it a std_msgs/msg/String topic?)", o.topic),
            }
        }
    };
    if let Some(out) = &o.out {
        touchstone_data::io::with_temp_then_rename(out, |tmp| -> Result<()> {
            let mut w = std::io::BufWriter::new(std::fs::File::create(tmp).with_context(|| tmp.display().to_string())?);
            for l in &lines {
                writeln!(w, "{l}")?;
            }
            w.flush()?;
            Ok(())
        })?;
    }
    Ok(EchoSummary { topic: o.topic.clone(), messages: count, stopped: stopped.to_string() })
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_json_object_gets_the_arrival_beside_its_fields_and_other_text_is_wrapped() {
        assert_eq!(super::line(r#"{"class":"ASPHALT"}"#, 5), r#"{"class":"ASPHALT","echo_received_ns":5}"#);
        assert_eq!(super::line("hello", 7), r#"{"data":"hello","echo_received_ns":7}"#);
    }
}
