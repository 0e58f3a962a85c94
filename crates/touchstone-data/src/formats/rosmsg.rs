//! ROS 2 messages as Touchstone reads them, from a bag or from a live topic: the message structs
//! (the ROS 2 Humble definitions, field for field: CDR is positional), one serde seed that
//! deserialises a message of a named type from any CDR deserializer (the `cdr` crate's for
//! bags, the DDS reader's for live topics, so both read the same structs), and the [`Decoder`]
//! that turns a topic's messages into channels.
//!
//! What is written here and why: no maintained Rust crate has the `sensor_msgs` /
//! `geometry_msgs` structs without a ROS install (r2r and rclrs generate them from a sourced
//! ROS), and a generic decoder from the bags' embedded schemas would be a dynamic-type system
//! for five fixed types.

use serde::de::{DeserializeSeed, Error as _};
use serde::Deserialize;

/// The message types this reader decodes.
pub const TYPES: [&str; 5] = [
    "sensor_msgs/msg/Imu",
    "geometry_msgs/msg/WrenchStamped",
    "sensor_msgs/msg/JointState",
    "geometry_msgs/msg/TwistStamped",
    "nav_msgs/msg/Odometry",
];

/// `builtin_interfaces/msg/Time`.
#[derive(Deserialize)]
pub struct Time {
    sec: i32,
    nanosec: u32,
}

/// A CDR string, read as the byte sequence it is on the wire (a u32 length, then the bytes and a
/// NUL). The `cdr` crate (0.2.4) allocates a string's declared length before checking it against
/// the message, so a damaged length made a 20-byte message allocate 4 GiB (found by the fuzz
/// suite); a sequence's elements are checked against the message one by one.
#[derive(Deserialize, PartialEq)]
#[serde(transparent)]
pub(crate) struct CdrString(#[allow(dead_code)] Vec<u8>);

impl CdrString {
    pub(crate) fn text(&self) -> std::result::Result<String, String> {
        let bytes = self.0.strip_suffix(&[0]).unwrap_or(&self.0);
        String::from_utf8(bytes.to_vec()).map_err(|e| format!("not a valid CDR message of this type: a string is not UTF-8 ({e})"))
    }
}

fn texts(strings: &[CdrString]) -> std::result::Result<Vec<String>, String> {
    strings.iter().map(CdrString::text).collect()
}

/// `std_msgs/msg/Header`.
#[derive(Deserialize)]
pub struct Header {
    stamp: Time,
    #[allow(dead_code)]
    frame_id: CdrString,
}

/// `geometry_msgs/msg/Vector3`.
#[derive(Deserialize)]
pub struct Vector3 {
    x: f64,
    y: f64,
    z: f64,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Deserialize)]
pub struct Quaternion {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

/// `sensor_msgs/msg/Imu`.
#[derive(Deserialize)]
pub struct Imu {
    header: Header,
    orientation: Quaternion,
    orientation_covariance: [f64; 9],
    angular_velocity: Vector3,
    #[allow(dead_code)]
    angular_velocity_covariance: [f64; 9],
    linear_acceleration: Vector3,
    #[allow(dead_code)]
    linear_acceleration_covariance: [f64; 9],
}

/// `sensor_msgs/msg/JointState`.
#[derive(Deserialize)]
pub struct JointState {
    header: Header,
    name: Vec<CdrString>,
    position: Vec<f64>,
    velocity: Vec<f64>,
    effort: Vec<f64>,
}

/// `geometry_msgs/msg/Wrench`.
#[derive(Deserialize)]
pub struct Wrench {
    force: Vector3,
    torque: Vector3,
}

/// `geometry_msgs/msg/WrenchStamped`.
#[derive(Deserialize)]
pub struct WrenchStamped {
    header: Header,
    wrench: Wrench,
}

/// `geometry_msgs/msg/Twist`.
#[derive(Deserialize)]
pub struct Twist {
    linear: Vector3,
    angular: Vector3,
}

/// `geometry_msgs/msg/TwistStamped`.
#[derive(Deserialize)]
pub struct TwistStamped {
    header: Header,
    twist: Twist,
}

/// `geometry_msgs/msg/Pose`.
#[derive(Deserialize)]
#[allow(dead_code)]
pub struct Pose {
    position: Vector3,
    orientation: Quaternion,
}

/// `geometry_msgs/msg/PoseWithCovariance`.
#[derive(Deserialize)]
#[allow(dead_code)]
pub struct PoseWithCovariance {
    pose: Pose,
    covariance: [[f64; 6]; 6],
}

/// `geometry_msgs/msg/TwistWithCovariance`.
#[derive(Deserialize)]
pub struct TwistWithCovariance {
    twist: Twist,
    #[allow(dead_code)]
    covariance: [[f64; 6]; 6],
}

/// `nav_msgs/msg/Odometry`.
#[derive(Deserialize)]
pub struct Odometry {
    header: Header,
    #[allow(dead_code)]
    child_frame_id: CdrString,
    #[allow(dead_code)]
    pose: PoseWithCovariance,
    twist: TwistWithCovariance,
}

fn stamp_ns(h: &Header) -> i64 {
    h.stamp.sec as i64 * 1_000_000_000 + h.stamp.nanosec as i64
}

fn xyz(v: &Vector3) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// One message of a type this reader decodes, as deserialised.
pub enum RosMessage {
    /// `sensor_msgs/msg/Imu`.
    Imu(Imu),
    /// `geometry_msgs/msg/WrenchStamped`.
    Wrench(WrenchStamped),
    /// `sensor_msgs/msg/JointState`.
    Joint(JointState),
    /// `geometry_msgs/msg/TwistStamped`.
    Twist(TwistStamped),
    /// `nav_msgs/msg/Odometry`.
    Odometry(Odometry),
    /// A type known by its definition (`super::msgdef`).
    Dynamic(super::msgdef::DynamicMessage),
}

/// Deserialises one message of the type it names from any serde deserializer of CDR: the `cdr`
/// crate's (bags, [`from_cdr`]) and the DDS reader's (live topics take messages with this seed).
#[derive(Clone, Copy)]
pub struct MessageSeed<'a> {
    /// The ROS 2 type name (`sensor_msgs/msg/Imu`).
    pub type_name: &'a str,
    /// The definition of a type this reader has no struct for.
    pub def: Option<&'a super::msgdef::MsgDef>,
}

impl<'de> DeserializeSeed<'de> for MessageSeed<'_> {
    type Value = RosMessage;
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> std::result::Result<RosMessage, D::Error> {
        if let Some(def) = self.def {
            return super::msgdef::DynamicSeed { def }.deserialize(d).map(RosMessage::Dynamic);
        }
        Ok(match self.type_name {
            "sensor_msgs/msg/Imu" => RosMessage::Imu(Imu::deserialize(d)?),
            "geometry_msgs/msg/WrenchStamped" => RosMessage::Wrench(WrenchStamped::deserialize(d)?),
            "sensor_msgs/msg/JointState" => RosMessage::Joint(JointState::deserialize(d)?),
            "geometry_msgs/msg/TwistStamped" => RosMessage::Twist(TwistStamped::deserialize(d)?),
            "nav_msgs/msg/Odometry" => RosMessage::Odometry(Odometry::deserialize(d)?),
            other => return Err(D::Error::custom(unsupported(other))),
        })
    }
}

fn unsupported(type_name: &str) -> String {
    format!("type `{type_name}`, which this reader does not decode (it decodes {})", TYPES.join(", "))
}

/// Whether this reader decodes messages of `type_name`.
pub fn is_supported(type_name: &str) -> bool {
    TYPES.contains(&type_name)
}

/// The type whose channels `channels` (a topic's, without the modality, as
/// [`Decoder::channel_names`] names them) are: how a live node knows which type to subscribe a
/// model's input topic with, from the channels the model was trained on.
pub fn type_for_channels(channels: &[String]) -> Option<&'static str> {
    let all = |prefixes: &[&str]| !channels.is_empty() && channels.iter().all(|c| prefixes.iter().any(|p| c.starts_with(p)));
    if all(&["orientation.", "angular_velocity.", "linear_acceleration."]) {
        Some("sensor_msgs/msg/Imu")
    } else if all(&["force.", "torque."]) {
        Some("geometry_msgs/msg/WrenchStamped")
    } else if all(&["twist.linear.", "twist.angular."]) {
        Some("nav_msgs/msg/Odometry")
    } else if all(&["linear.", "angular."]) {
        Some("geometry_msgs/msg/TwistStamped")
    } else if !channels.is_empty() && channels.iter().all(|c| [".position", ".velocity", ".effort"].iter().any(|f| c.ends_with(f))) {
        Some("sensor_msgs/msg/JointState")
    } else {
        None
    }
}

/// One serialised message (the 4-byte CDR encapsulation header, then the body) of `type_name`
/// (`def`: its definition, for a type this reader has no struct for).
pub fn from_cdr(type_name: &str, def: Option<&super::msgdef::MsgDef>, data: &[u8]) -> std::result::Result<RosMessage, String> {
    let bad = |e: cdr::Error| format!("not a valid CDR message of this type: {e}");
    let (head, body) = data.split_at_checked(4).ok_or_else(|| format!("not a CDR message: {} bytes, shorter than its 4-byte header", data.len()))?;
    let seed = MessageSeed { type_name, def };
    let limit = cdr::Bounded(body.len() as u64);
    match head[1] {
        0 | 2 => seed.deserialize(&mut cdr::Deserializer::<_, _, cdr::BigEndian>::new(body, limit)).map_err(bad),
        1 | 3 => seed.deserialize(&mut cdr::Deserializer::<_, _, cdr::LittleEndian>::new(body, limit)).map_err(bad),
        k => Err(format!("not a CDR message: encapsulation kind {k} (expected 0–3)")),
    }
}

/// One `std_msgs/msg/String` message's text.
pub fn text_from_cdr(data: &[u8]) -> std::result::Result<String, String> {
    #[derive(Deserialize)]
    struct Text {
        data: CdrString,
    }
    let t: Text = cdr::deserialize_from(data, cdr::Bounded(data.len() as u64)).map_err(|e| format!("not a valid CDR message of this type: {e}"))?;
    t.data.text()
}

/// A `JointState` field a topic's channels take.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum JointField {
    /// `position`.
    Position,
    /// `velocity`.
    Velocity,
    /// `effort`.
    Effort,
}

impl JointField {
    /// The field's name in the message.
    pub fn name(self) -> &'static str {
        match self {
            JointField::Position => "position",
            JointField::Velocity => "velocity",
            JointField::Effort => "effort",
        }
    }
    /// The field named `name`.
    pub fn parse(name: &str) -> std::result::Result<JointField, String> {
        match name {
            "position" => Ok(JointField::Position),
            "velocity" => Ok(JointField::Velocity),
            "effort" => Ok(JointField::Effort),
            other => Err(format!("`{other}`: expected position, velocity or effort")),
        }
    }
    fn of(m: &JointState, f: JointField) -> &[f64] {
        match f {
            JointField::Position => &m.position,
            JointField::Velocity => &m.velocity,
            JointField::Effort => &m.effort,
        }
    }
}

/// How one topic's messages become channels; fixed by the topic's first message (the IMU's
/// orientation when its covariance does not mark it unset, the joints a `JointState` names).
#[derive(Debug, Clone, PartialEq)]
pub struct Decoder(Kind);

#[derive(Debug, Clone, PartialEq)]
enum Kind {
    Imu { orientation: bool },
    Wrench,
    Twist,
    Odometry,
    Joint { names: Vec<String>, fields: Vec<JointField> },
    Dynamic { def: std::sync::Arc<super::msgdef::MsgDef> },
}

impl Decoder {
    /// The decoder of a type known by its definition.
    pub fn dynamic(def: super::msgdef::MsgDef) -> Decoder {
        Decoder(Kind::Dynamic { def: std::sync::Arc::new(def) })
    }

    /// The definition of a type known by it (`None` for the built-in types).
    pub fn definition(&self) -> Option<&super::msgdef::MsgDef> {
        match &self.0 {
            Kind::Dynamic { def } => Some(def),
            _ => None,
        }
    }

    /// Whether its messages carry a header stamp (every built-in type does; a definition-only
    /// type when it starts with `std_msgs/Header header`).
    pub fn has_stamp(&self) -> bool {
        self.definition().is_none_or(|d| d.has_header())
    }

    /// The decoder topic `topic`'s first message `first` calls for (`joint`: the `joint=`
    /// option's fields; by default those the message fills).
    pub fn for_first(topic: &str, first: &RosMessage, joint: Option<&[JointField]>) -> std::result::Result<Decoder, String> {
        Ok(Decoder(match first {
            RosMessage::Imu(m) => Kind::Imu { orientation: m.orientation_covariance[0] != -1.0 },
            RosMessage::Wrench(_) => Kind::Wrench,
            RosMessage::Twist(_) => Kind::Twist,
            RosMessage::Odometry(_) => Kind::Odometry,
            RosMessage::Dynamic(_) => return Err(format!("topic `{topic}`: a definition-only type's decoder is made from its definition")),
            RosMessage::Joint(m) => {
                let fields = match joint {
                    Some(f) => f.to_vec(),
                    None => [JointField::Position, JointField::Velocity, JointField::Effort]
                        .into_iter()
                        .filter(|&f| !JointField::of(m, f).is_empty())
                        .collect(),
                };
                if m.name.is_empty() || fields.is_empty() {
                    return Err(format!("topic `{topic}`: the first JointState names no joints or fills no field"));
                }
                Kind::Joint { names: texts(&m.name)?, fields }
            }
        }))
    }

    /// The channels' names (without the modality), in column order.
    pub fn channel_names(&self) -> Vec<String> {
        let axes = |prefix: &str| ["x", "y", "z"].map(|a| format!("{prefix}.{a}")).to_vec();
        match &self.0 {
            Kind::Imu { orientation } => {
                let mut v = if *orientation { ["x", "y", "z", "w"].map(|a| format!("orientation.{a}")).to_vec() } else { Vec::new() };
                v.extend(axes("angular_velocity"));
                v.extend(axes("linear_acceleration"));
                v
            }
            Kind::Wrench => [axes("force"), axes("torque")].concat(),
            Kind::Twist => [axes("linear"), axes("angular")].concat(),
            Kind::Odometry => [axes("twist.linear"), axes("twist.angular")].concat(),
            Kind::Joint { names, fields } => fields.iter().flat_map(|f| names.iter().map(move |n| format!("{n}.{}", f.name()))).collect(),
            Kind::Dynamic { def } => def.channel_names(),
        }
    }

    /// One message's header stamp (ns since the epoch; 0 for a type without one: see
    /// [`Decoder::has_stamp`]) and values.
    pub fn decode(&self, m: &RosMessage) -> std::result::Result<(i64, Vec<f64>), String> {
        Ok(match (&self.0, m) {
            (Kind::Imu { orientation }, RosMessage::Imu(m)) => {
                let mut v = if *orientation { vec![m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w] } else { Vec::new() };
                v.extend(xyz(&m.angular_velocity));
                v.extend(xyz(&m.linear_acceleration));
                (stamp_ns(&m.header), v)
            }
            (Kind::Wrench, RosMessage::Wrench(m)) => (stamp_ns(&m.header), [xyz(&m.wrench.force), xyz(&m.wrench.torque)].concat()),
            (Kind::Twist, RosMessage::Twist(m)) => (stamp_ns(&m.header), [xyz(&m.twist.linear), xyz(&m.twist.angular)].concat()),
            (Kind::Odometry, RosMessage::Odometry(m)) => (stamp_ns(&m.header), [xyz(&m.twist.twist.linear), xyz(&m.twist.twist.angular)].concat()),
            (Kind::Joint { names, fields }, RosMessage::Joint(m)) => {
                let got = texts(&m.name)?;
                if &got != names {
                    return Err(format!("joints [{}] differ from the first message's [{}]", got.join(", "), names.join(", ")));
                }
                let mut v = Vec::with_capacity(names.len() * fields.len());
                for &f in fields {
                    let x = JointField::of(m, f);
                    if x.len() != names.len() {
                        return Err(format!("{} has {} values for {} joints", f.name(), x.len(), names.len()));
                    }
                    v.extend_from_slice(x);
                }
                (stamp_ns(&m.header), v)
            }
            (Kind::Dynamic { def }, RosMessage::Dynamic(m)) => {
                let want = def.channel_names().len();
                if m.values.len() != want {
                    return Err(format!("{} numeric fields, the definition has {want}", m.values.len()));
                }
                (m.stamp_ns.unwrap_or(0), m.values.clone())
            }
            _ => return Err("a message of another type than the topic's first".into()),
        })
    }
}
