//! The DDS participant every command opens: its domain, how far discovery reaches, the QoS
//! profiles, and ROS 2 names.

use anyhow::{anyhow, bail, Context as _, Result};
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::qos::{Durability, History, Liveliness, Reliability, WhenFull};
use ros2_client::{Context, MessageTypeName, Name, Node, NodeName, NodeOptions, QosProfile};
use serde::{Deserialize, Serialize};
use std::net::Ipv4Addr;
use std::time::Duration;

/// Where a participant looks for peers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Discovery {
    /// This host only (ROS 2's `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`): discovery and data go
    /// over the loopback interface alone, so nothing leaves the machine.
    Localhost,
    /// Every network interface (ROS 2's default `SUBNET`): what a robot whose sensors or viewers
    /// run on other computers needs.
    Subnet,
}

/// The DDS options every `ros2` command takes.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, clap::Args)]
pub struct DdsOptions {
    /// The DDS domain (default: `ROS_DOMAIN_ID`, else 0).
    #[arg(long)]
    pub domain_id: Option<u16>,
    /// How far discovery reaches (default: `ROS_AUTOMATIC_DISCOVERY_RANGE` when it is LOCALHOST
    /// or SUBNET, else localhost — never the network unless asked for).
    #[arg(long, value_enum)]
    pub discovery: Option<Discovery>,
}

impl DdsOptions {
    /// The domain: the flag, else `ROS_DOMAIN_ID`, else 0.
    pub fn domain(&self) -> Result<u16> {
        if let Some(d) = self.domain_id {
            return check_domain(d);
        }
        match std::env::var("ROS_DOMAIN_ID") {
            Ok(v) if !v.trim().is_empty() => {
                let d = v.trim().parse::<u16>().map_err(|_| anyhow!("ROS_DOMAIN_ID=`{v}`: expected a domain id 0–232"))?;
                check_domain(d)
            }
            _ => Ok(0),
        }
    }

    /// The discovery range: the flag, else `ROS_AUTOMATIC_DISCOVERY_RANGE`, else localhost.
    pub fn range(&self) -> Result<Discovery> {
        if let Some(d) = self.discovery {
            return Ok(d);
        }
        match std::env::var("ROS_AUTOMATIC_DISCOVERY_RANGE").as_deref().map(str::trim) {
            Err(_) | Ok("") | Ok("LOCALHOST") | Ok("SYSTEM_DEFAULT") => Ok(Discovery::Localhost),
            Ok("SUBNET") => Ok(Discovery::Subnet),
            Ok(other) => bail!("ROS_AUTOMATIC_DISCOVERY_RANGE=`{other}`: expected LOCALHOST or SUBNET"),
        }
    }

    /// A DDS participant on this domain and discovery range.
    pub fn context(&self) -> Result<Context> {
        let domain = self.domain()?;
        let mut builder = DomainParticipantBuilder::new(domain);
        if self.range()? == Discovery::Localhost {
            // Multicast joins, multicast sends and advertised locators on the loopback interface
            // only; peers on this host are also announced to directly on 127.0.0.1.
            builder = builder.with_only_networks([Ipv4Addr::LOCALHOST]);
        }
        let participant = builder.build().map_err(|e| anyhow!("opening DDS domain {domain}: {e:?}"))?;
        Context::from_domain_participant(participant).map_err(|e| anyhow!("opening DDS domain {domain}: {e:?}"))
    }
}

/// Domain ids ROS 2 allows (the RTPS port formula runs out above 232).
fn check_domain(d: u16) -> Result<u16> {
    if d > 232 {
        bail!("--domain-id {d}: expected 0–232 (ROS 2's range)");
    }
    Ok(d)
}

/// A ROS 2 node named `name` in the `/touchstone` namespace.
pub fn node(context: &Context, name: &str) -> Result<Node> {
    let name = NodeName::new("/touchstone", name).map_err(|e| anyhow!("node name `{name}`: {e:?}"))?;
    context.new_node(name, NodeOptions::new().enable_rosout(false)).map_err(|e| anyhow!("creating the ROS 2 node: {e:?}"))
}

/// ROS 2's sensor-data profile (`rmw_qos_profile_sensor_data`): best effort, keep the last 5,
/// volatile. ros2-client has no preset for it.
pub fn sensor_qos() -> QosProfile {
    QosProfile {
        reliability: Reliability::BestEffort,
        durability: Durability::Volatile,
        history: History::KeepLast { depth: 5 },
        deadline: None,
        lifespan: None,
        liveliness: Liveliness::Automatic,
        liveliness_lease: None,
    }
}

/// Reliable, volatile, keeping the last `depth` (ROS 2's default profile has depth 10).
pub fn reliable_qos(depth: usize) -> QosProfile {
    QosProfile {
        reliability: Reliability::Reliable { when_full: WhenFull::Wait(Duration::from_millis(100)) },
        history: History::KeepLast { depth },
        ..sensor_qos()
    }
}

/// A topic's QoS as the `--qos` flag names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum QosChoice {
    /// The sensor-data profile: best effort, keep last 5, volatile.
    #[default]
    Sensor,
    /// Reliable, keep last 10, volatile.
    Reliable,
}

impl QosChoice {
    /// The profile.
    pub fn profile(self) -> QosProfile {
        match self {
            QosChoice::Sensor => sensor_qos(),
            QosChoice::Reliable => reliable_qos(10),
        }
    }
}

/// A ROS 2 topic name (`/imu/data`).
pub fn topic_name(topic: &str) -> Result<Name> {
    Name::parse(topic).map_err(|e| anyhow!("topic `{topic}`: not a ROS 2 topic name ({e:?})"))
}

/// A ROS 2 type name (`sensor_msgs/msg/Imu`) as DDS names it.
pub fn message_type(type_name: &str) -> Result<MessageTypeName> {
    match type_name.split('/').collect::<Vec<_>>()[..] {
        [package, "msg", name] if !package.is_empty() && !name.is_empty() => Ok(MessageTypeName::new(package, name)),
        _ => bail!("type `{type_name}`: expected PACKAGE/msg/NAME"),
    }
}

/// The ROS 2 form (`sensor_msgs/msg/Imu`) of a DDS type name (`sensor_msgs::msg::dds_::Imu_`).
pub fn ros_type_of_dds(dds: &str) -> String {
    let parts: Vec<&str> = dds.split("::").collect();
    match parts[..] {
        [package, kind, "dds_", name] => format!("{package}/{kind}/{}", name.strip_suffix('_').unwrap_or(name)),
        _ => dds.to_string(),
    }
}

/// The DDS form of a ROS 2 topic name (`/imu/data` → `rt/imu/data`).
pub fn dds_topic(topic: &str) -> String {
    format!("rt{}", if topic.starts_with('/') { topic.to_string() } else { format!("/{topic}") })
}

/// The topics a participant has discovered writers on, with their ROS 2 types.
pub fn writer_types(context: &Context) -> Vec<(String, String)> {
    context
        .domain_participant()
        .discovered_writers()
        .iter()
        .map(|w| (w.publication_topic_data.topic_name.clone(), ros_type_of_dds(&w.publication_topic_data.type_name)))
        .collect()
}

/// Wall-clock time, ns since the epoch.
pub fn wall_ns() -> i64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos() as i64).unwrap_or(0)
}

/// SIGINT and SIGTERM as a flag a loop reads: the command stops cleanly, its output complete.
pub fn stop_flag() -> Result<std::sync::Arc<std::sync::atomic::AtomicBool>> {
    let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, flag.clone()).context("installing the SIGINT/SIGTERM handler")?;
    }
    Ok(flag)
}

/// A failed publish in words (the message itself is left out: it can be large).
pub fn write_error<D>(e: ros2_client::WriteError<D>) -> String {
    use ros2_client::WriteError as W;
    match e {
        W::Serialization { reason, .. } => format!("the message did not serialise: {reason}"),
        W::Poisoned { reason, .. } | W::Internal { reason } | W::Middleware { reason, .. } => reason,
        W::Io(e) => e.to_string(),
        W::WouldBlock { .. } => "the reliable send window stayed full".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn type_names_convert_both_ways() {
        assert_eq!(ros_type_of_dds("sensor_msgs::msg::dds_::Imu_"), "sensor_msgs/msg/Imu");
        assert_eq!(message_type("sensor_msgs/msg/Imu").unwrap().dds_msg_type(), "sensor_msgs::msg::dds_::Imu_");
        assert!(message_type("Imu").is_err());
        assert_eq!(dds_topic("/imu/data"), "rt/imu/data");
    }

    #[test]
    fn domain_ids_past_232_are_refused() {
        let o = DdsOptions { domain_id: Some(233), discovery: None };
        assert!(o.domain().unwrap_err().to_string().contains("0–232"));
        assert_eq!(DdsOptions { domain_id: Some(7), discovery: None }.domain().unwrap(), 7);
    }
}
