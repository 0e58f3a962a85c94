//! Message types known only by their definition: the `.msg` text that MCAP bags embed (ROS 2's
//! `ros2msg` schema encoding: the type's own fields, then each type it uses after a
//! `================` line and `MSG: package/Type`), or `.msg` files under a folder
//! (`msg_path=DIR`: `DIR/package/msg/Type.msg` or `DIR/Type.msg`). A message of such a type is
//! deserialised field by field through serde ([`DynamicSeed`]), so the same code reads it from a
//! bag (the `cdr` crate) and from a live topic (the DDS reader), into its numeric fields: nested
//! fields flattened as `a.b`, fixed arrays indexed (`a.0`, `a.1`, ...); strings and
//! variable-length sequences are read past (they have no fixed channels). A `header` field of
//! type `std_msgs/Header` gives the stamp.
//!
//! Written here: no maintained Rust crate parses `.msg` definitions without a ROS install
//! (`ros2-client` has no dynamic types; `rosidl` generators are C/Python).

use serde::de::{DeserializeSeed, Error as _, SeqAccess, Visitor};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

/// A primitive ROS 2 type.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Prim {
    Bool,
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    I64,
    U64,
    F32,
    F64,
}

#[derive(Debug, Clone, PartialEq)]
enum Base {
    Prim(Prim),
    Str,
    Nested(String),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Shape {
    One,
    Fixed(usize),
    /// Variable length (bounded or not): read past.
    Seq,
}

#[derive(Debug, Clone, PartialEq)]
struct Field {
    name: String,
    base: Base,
    shape: Shape,
}

/// A message type and every type it uses, by full name (`package/Type`).
#[derive(Debug, Clone, PartialEq)]
pub struct MsgDef {
    root: String,
    types: BTreeMap<String, Vec<Field>>,
}

/// `package/msg/Type` and `package/Type` name the same type.
fn canonical(name: &str) -> String {
    match name.split('/').collect::<Vec<_>>()[..] {
        [p, "msg", t] => format!("{p}/{t}"),
        _ => name.to_string(),
    }
}

fn prim(t: &str) -> Option<Prim> {
    Some(match t {
        "bool" => Prim::Bool,
        "int8" => Prim::I8,
        "uint8" | "byte" | "char" => Prim::U8,
        "int16" => Prim::I16,
        "uint16" => Prim::U16,
        "int32" => Prim::I32,
        "uint32" => Prim::U32,
        "int64" => Prim::I64,
        "uint64" => Prim::U64,
        "float32" => Prim::F32,
        "float64" => Prim::F64,
        _ => return None,
    })
}

/// The fields of one `.msg` text (of type `package/Type`: nested names without a package are
/// that package's).
fn parse_fields(text: &str, package: &str) -> std::result::Result<Vec<Field>, String> {
    let mut fields = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let mut parts = line.split_whitespace();
        let (Some(ty), Some(name)) = (parts.next(), parts.next()) else {
            return Err(format!("line {}: `{line}`: expected TYPE NAME", i + 1));
        };
        // A constant (`int32 X=1` or `int32 X = 1`).
        if name.contains('=') || parts.next().is_some_and(|p| p.starts_with('=')) {
            continue;
        }
        let (base, shape) = match ty.find('[') {
            None => (ty, Shape::One),
            Some(k) => {
                let inside = ty[k + 1..].strip_suffix(']').ok_or_else(|| format!("line {}: `{ty}`: an unclosed array", i + 1))?;
                let shape = if inside.is_empty() || inside.starts_with("<=") {
                    Shape::Seq
                } else {
                    Shape::Fixed(inside.parse().map_err(|_| format!("line {}: `{ty}`: array length `{inside}` is not a number", i + 1))?)
                };
                (&ty[..k], shape)
            }
        };
        let base = base.split("<=").next().unwrap_or(base);
        let base = match base {
            "string" => Base::Str,
            // CDR writes a wstring as UTF-16 or UTF-32 code units, as the writer's vendor chose.
            "wstring" => return Err(format!("line {}: `{ty}`: wstring fields are not read (their CDR width differs between DDS vendors)", i + 1)),
            b => match prim(b) {
                Some(p) => Base::Prim(p),
                None if b == "Header" => Base::Nested("std_msgs/Header".into()),
                None if b.contains('/') => Base::Nested(canonical(b)),
                None => Base::Nested(format!("{package}/{b}")),
            },
        };
        fields.push(Field { name: name.to_string(), base, shape });
    }
    Ok(fields)
}

/// `builtin_interfaces/Time` and `std_msgs/Header`, which bags' schemas may leave out.
const BUILTIN: [(&str, &str); 3] = [
    ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec"),
    ("builtin_interfaces/Duration", "int32 sec\nuint32 nanosec"),
    ("std_msgs/Header", "builtin_interfaces/Time stamp\nstring frame_id"),
];

impl MsgDef {
    /// A definition from `ros2msg` schema text (MCAP's embedded schemas).
    pub fn from_schema(type_name: &str, text: &str) -> std::result::Result<MsgDef, String> {
        let root = canonical(type_name);
        let mut types = BTreeMap::new();
        let mut name = root.clone();
        let mut body = String::new();
        let flush = |name: &str, body: &str, types: &mut BTreeMap<String, Vec<Field>>| -> std::result::Result<(), String> {
            let package = name.split('/').next().unwrap_or("");
            types.insert(name.to_string(), parse_fields(body, package).map_err(|e| format!("the definition of {name}, {e}"))?);
            Ok(())
        };
        for line in text.lines() {
            if line.starts_with("====") {
                flush(&name, &body, &mut types)?;
                body.clear();
                name.clear();
            } else if let Some(n) = line.strip_prefix("MSG: ").filter(|_| name.is_empty()) {
                name = canonical(n.trim());
            } else {
                body.push_str(line);
                body.push('\n');
            }
        }
        flush(&name, &body, &mut types)?;
        let mut def = MsgDef { root, types };
        def.complete(None)?;
        Ok(def)
    }

    /// A definition from `.msg` files under `dir` (`dir/package/msg/Type.msg`, or
    /// `dir/Type.msg`), with every type it uses.
    pub fn from_msg_path(type_name: &str, dir: &Path) -> std::result::Result<MsgDef, String> {
        let mut def = MsgDef { root: canonical(type_name), types: BTreeMap::new() };
        def.complete(Some(dir))?;
        Ok(def)
    }

    /// Fills in the types used but not defined: the built-in ones, then `.msg` files under `dir`.
    fn complete(&mut self, dir: Option<&Path>) -> std::result::Result<(), String> {
        let mut want = vec![self.root.clone()];
        while let Some(name) = want.pop() {
            if !self.types.contains_key(&name) {
                let text = match BUILTIN.iter().find(|(n, _)| *n == name) {
                    Some((_, t)) => t.to_string(),
                    None => read_msg_file(&name, dir)?,
                };
                let package = name.split('/').next().unwrap_or("").to_string();
                self.types.insert(name.clone(), parse_fields(&text, &package).map_err(|e| format!("the definition of {name}, {e}"))?);
            }
            for f in &self.types[&name] {
                if let Base::Nested(n) = &f.base {
                    if !self.types.contains_key(n) && !want.contains(n) {
                        want.push(n.clone());
                    }
                }
            }
            if want.len() > 1000 {
                return Err(format!("{}: more than 1000 nested types", self.root));
            }
        }
        // A type that contains itself has no finite CDR form.
        self.channel_names_of(&self.root, "", 0)?;
        Ok(())
    }

    /// The numeric channels, in wire order (`a.b`, `a.0`).
    pub fn channel_names(&self) -> Vec<String> {
        self.channel_names_of(&self.root, "", 0).unwrap_or_default()
    }

    fn channel_names_of(&self, ty: &str, prefix: &str, depth: usize) -> std::result::Result<Vec<String>, String> {
        if depth > 32 {
            return Err(format!("{}: types nest more than 32 deep (a type that contains itself?)", self.root));
        }
        let mut out = Vec::new();
        let fields = self.types.get(ty).ok_or_else(|| format!("{}: no definition of {ty}", self.root))?;
        for f in fields {
            // The header's stamp is the message's time, not a channel.
            if depth == 0 && f.name == "header" && f.base == Base::Nested("std_msgs/Header".into()) {
                continue;
            }
            let name = format!("{prefix}{}", f.name);
            let each = |n: &str| -> std::result::Result<Vec<String>, String> {
                Ok(match &f.base {
                    Base::Prim(_) => vec![n.to_string()],
                    Base::Str => Vec::new(),
                    Base::Nested(t) => self.channel_names_of(t, &format!("{n}."), depth + 1)?,
                })
            };
            match f.shape {
                Shape::One => out.extend(each(&name)?),
                Shape::Fixed(k) => {
                    for i in 0..k {
                        out.extend(each(&format!("{name}.{i}"))?);
                    }
                }
                Shape::Seq => {}
            }
        }
        Ok(out)
    }

    /// Whether the type starts with a `std_msgs/Header header` (its stamp is the message's time).
    pub fn has_header(&self) -> bool {
        self.types[&self.root].first().is_some_and(|f| f.name == "header" && f.base == Base::Nested("std_msgs/Header".into()))
    }
}

fn read_msg_file(name: &str, dir: Option<&Path>) -> std::result::Result<String, String> {
    let Some(dir) = dir else {
        return Err(format!("the schema does not define {name} (name a folder of .msg files with msg_path=)"));
    };
    let (package, ty) = name.split_once('/').unwrap_or(("", name));
    let candidates = [dir.join(package).join("msg").join(format!("{ty}.msg")), dir.join(format!("{ty}.msg"))];
    for c in &candidates {
        if c.is_file() {
            return crate::io::read_text(c, crate::io::MAX_TEXT_BYTES).map_err(|e| e.to_string());
        }
    }
    Err(format!("no definition of {name}: neither {} nor {}", candidates[0].display(), candidates[1].display()))
}

/// One message of a definition-only type: the header stamp (when it has one) and the numeric
/// fields, in channel order.
#[derive(Debug, Clone, PartialEq)]
pub struct DynamicMessage {
    /// The header stamp, ns since the epoch.
    pub stamp_ns: Option<i64>,
    /// The numeric fields.
    pub values: Vec<f64>,
}

/// Deserialises a [`DynamicMessage`] of `def` from any CDR deserializer.
#[derive(Clone, Copy)]
pub struct DynamicSeed<'a> {
    /// The type's definition.
    pub def: &'a MsgDef,
}

impl<'de> DeserializeSeed<'de> for DynamicSeed<'_> {
    type Value = DynamicMessage;
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> std::result::Result<DynamicMessage, D::Error> {
        let mut out = Reader { def: self.def, values: Vec::new(), stamp: None };
        StructSeed { ty: &self.def.root, depth: 0, out: &mut out }.deserialize(d)?;
        Ok(DynamicMessage { stamp_ns: out.stamp, values: out.values })
    }
}

struct Reader<'a> {
    def: &'a MsgDef,
    values: Vec<f64>,
    stamp: Option<i64>,
}

/// One struct: its fields as a CDR tuple.
struct StructSeed<'a, 'b> {
    ty: &'a str,
    depth: usize,
    out: &'b mut Reader<'a>,
}

impl<'de> DeserializeSeed<'de> for StructSeed<'_, '_> {
    type Value = ();
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> std::result::Result<(), D::Error> {
        let n = self.out.def.types.get(self.ty).map_or(0, Vec::len);
        d.deserialize_tuple(n, self)
    }
}

impl<'de> Visitor<'de> for StructSeed<'_, '_> {
    type Value = ();
    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "a {} message", self.ty)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> std::result::Result<(), A::Error> {
        let def = self.out.def;
        let fields = def.types.get(self.ty).ok_or_else(|| A::Error::custom(format!("no definition of {}", self.ty)))?;
        for f in fields {
            let header = self.depth == 0 && f.name == "header" && f.base == Base::Nested("std_msgs/Header".into());
            if header {
                let h: HeaderOnly = seq.next_element()?.ok_or_else(|| A::Error::custom("the message ends inside its header"))?;
                self.out.stamp = Some(h.sec as i64 * 1_000_000_000 + h.nanosec as i64);
                continue;
            }
            let keep = !matches!(f.shape, Shape::Seq);
            seq.next_element_seed(FieldSeed { field: f, depth: self.depth, keep, out: &mut *self.out })?
                .ok_or_else(|| A::Error::custom(format!("the message ends before field `{}`", f.name)))?;
        }
        Ok(())
    }
}

/// `std_msgs/Header` as it is on the wire.
#[derive(Deserialize)]
struct HeaderOnly {
    sec: i32,
    nanosec: u32,
    #[allow(dead_code)]
    frame_id: super::rosmsg::CdrString,
}

/// One field (a value, a fixed array or a sequence), its numbers kept or read past.
struct FieldSeed<'a, 'b> {
    field: &'a Field,
    depth: usize,
    keep: bool,
    out: &'b mut Reader<'a>,
}

impl<'de> DeserializeSeed<'de> for FieldSeed<'_, '_> {
    type Value = ();
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> std::result::Result<(), D::Error> {
        match self.field.shape {
            Shape::One => ElementSeed { base: &self.field.base, depth: self.depth, keep: self.keep, out: self.out }.deserialize(d),
            Shape::Fixed(n) => d.deserialize_tuple(n, self),
            Shape::Seq => d.deserialize_seq(self),
        }
    }
}

impl<'de> Visitor<'de> for FieldSeed<'_, '_> {
    type Value = ();
    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "the elements of `{}`", self.field.name)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> std::result::Result<(), A::Error> {
        while seq.next_element_seed(ElementSeed { base: &self.field.base, depth: self.depth, keep: self.keep, out: &mut *self.out })?.is_some() {}
        Ok(())
    }
}

/// One element of a field's base type.
struct ElementSeed<'a, 'b> {
    base: &'a Base,
    depth: usize,
    keep: bool,
    out: &'b mut Reader<'a>,
}

impl<'de> DeserializeSeed<'de> for ElementSeed<'_, '_> {
    type Value = ();
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> std::result::Result<(), D::Error> {
        let v = match self.base {
            Base::Str => {
                super::rosmsg::CdrString::deserialize(d)?;
                return Ok(());
            }
            Base::Nested(t) => {
                if !self.keep {
                    // Read past: the values of a sequence's elements are not channels.
                    let mut past = Reader { def: self.out.def, values: Vec::new(), stamp: None };
                    return StructSeed { ty: t, depth: self.depth + 1, out: &mut past }.deserialize(d);
                }
                return StructSeed { ty: t, depth: self.depth + 1, out: self.out }.deserialize(d);
            }
            Base::Prim(p) => match p {
                Prim::Bool => bool::deserialize(d)? as u8 as f64,
                Prim::I8 => i8::deserialize(d)? as f64,
                Prim::U8 => u8::deserialize(d)? as f64,
                Prim::I16 => i16::deserialize(d)? as f64,
                Prim::U16 => u16::deserialize(d)? as f64,
                Prim::I32 => i32::deserialize(d)? as f64,
                Prim::U32 => u32::deserialize(d)? as f64,
                Prim::I64 => i64::deserialize(d)? as f64,
                Prim::U64 => u64::deserialize(d)? as f64,
                Prim::F32 => f32::deserialize(d)? as f64,
                Prim::F64 => f64::deserialize(d)?,
            },
        };
        if self.keep {
            self.out.values.push(v);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const VESC: &str = "std_msgs/Header header\nfloat64[3] ypr  # yaw, pitch, roll\nstring label\nfloat32[] history\nint32 MODE_A=1\nImuSample sample\n================================================================================\nMSG: my_sensors/ImuSample\nfloat64 ax\nuint8 flags\n";

    #[test]
    fn a_schema_gives_numeric_channels_in_wire_order() {
        let d = MsgDef::from_schema("my_sensors/msg/VescImu", VESC).unwrap();
        assert_eq!(d.channel_names(), ["ypr.0", "ypr.1", "ypr.2", "sample.ax", "sample.flags"]);
        assert!(d.has_header());
        assert!(MsgDef::from_schema("a/msg/B", "Missing m\n").unwrap_err().contains("a/Missing"));
    }

    /// CDR bytes of a `my_sensors/VescImu`, laid out by hand (little endian, alignment relative
    /// to the body), read back through the `cdr` crate.
    #[test]
    fn a_message_reads_its_numbers_and_reads_past_strings_and_sequences() {
        let d = MsgDef::from_schema("my_sensors/msg/VescImu", VESC).unwrap();
        let mut b: Vec<u8> = Vec::new();
        b.extend(7i32.to_le_bytes()); // stamp.sec
        b.extend(9u32.to_le_bytes()); // stamp.nanosec
        b.extend(2u32.to_le_bytes()); // frame_id "a\0"
        b.extend(b"a\0");
        b.extend([0u8; 2]); // align to 8
        for v in [1.0f64, 2.0, 3.0] {
            b.extend(v.to_le_bytes());
        }
        b.extend(3u32.to_le_bytes()); // label "hi\0"
        b.extend(b"hi\0");
        b.push(0); // align to 4
        b.extend(2u32.to_le_bytes()); // history: 2 float32
        b.extend(0.5f32.to_le_bytes());
        b.extend(0.25f32.to_le_bytes());
        b.extend([0u8; 4]); // align to 8
        b.extend(4.5f64.to_le_bytes()); // sample.ax
        b.push(3); // sample.flags
        let mut de = cdr::Deserializer::<_, _, cdr::LittleEndian>::new(&b[..], cdr::Bounded(b.len() as u64));
        let m = DynamicSeed { def: &d }.deserialize(&mut de).unwrap();
        assert_eq!(m.stamp_ns, Some(7_000_000_009));
        assert_eq!(m.values, vec![1.0, 2.0, 3.0, 4.5, 3.0]);
    }
}
