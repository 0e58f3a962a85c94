//! A small builder over the ONNX protobuf types of `onnx-protobuf`: nodes with generated
//! names, float and integer initialisers, attributes, and the typed graph inputs and outputs.

use onnx_protobuf::attribute_proto::AttributeType;
use onnx_protobuf::tensor_proto::DataType;
use onnx_protobuf::tensor_shape_proto::{dimension, Dimension};
use onnx_protobuf::{type_proto, AttributeProto, GraphProto, NodeProto, TensorProto, TensorShapeProto, TypeProto, ValueInfoProto};

/// One dimension of a graph input or output: fixed, or named and left to the caller (the batch).
#[derive(Debug, Clone, PartialEq)]
pub enum Dim {
    /// A fixed size.
    Fixed(usize),
    /// A symbolic size (`"batch"`).
    Named(&'static str),
}

/// A node attribute.
pub enum Attr {
    /// One integer.
    Int(&'static str, i64),
    /// Integers.
    Ints(&'static str, Vec<i64>),
    /// One float.
    Float(&'static str, f32),
    /// One string.
    Str(&'static str, &'static str),
}

impl Attr {
    fn proto(self) -> AttributeProto {
        let mut a = AttributeProto::new();
        match self {
            Attr::Int(name, v) => {
                a.name = name.into();
                a.type_ = AttributeType::INT.into();
                a.i = v;
            }
            Attr::Ints(name, v) => {
                a.name = name.into();
                a.type_ = AttributeType::INTS.into();
                a.ints = v;
            }
            Attr::Float(name, v) => {
                a.name = name.into();
                a.type_ = AttributeType::FLOAT.into();
                a.f = v;
            }
            Attr::Str(name, v) => {
                a.name = name.into();
                a.type_ = AttributeType::STRING.into();
                a.s = v.as_bytes().to_vec();
            }
        }
        a
    }
}

/// A graph under construction: its nodes in topological order (each node is added after its
/// inputs exist) and its initialisers.
#[derive(Default)]
pub struct Graph {
    nodes: Vec<NodeProto>,
    initializers: Vec<TensorProto>,
    next: usize,
    /// Graph inputs of int64 elements (every other input and output is float).
    int64_inputs: Vec<String>,
}

impl Graph {
    fn fresh(&mut self, hint: &str) -> String {
        self.next += 1;
        format!("{hint}_{}", self.next)
    }

    /// A float initialiser of shape `dims` (row-major `data`); returns its name.
    pub fn floats(&mut self, hint: &str, dims: &[usize], data: Vec<f32>) -> String {
        assert_eq!(dims.iter().product::<usize>(), data.len(), "{hint}: {dims:?} does not hold {} values", data.len());
        let name = self.fresh(hint);
        let mut t = TensorProto::new();
        t.name = name.clone();
        t.data_type = DataType::FLOAT as i32;
        t.dims = dims.iter().map(|&d| d as i64).collect();
        // Little-endian raw bytes: what every ONNX reader expects in `raw_data`.
        t.raw_data = data.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.initializers.push(t);
        name
    }

    /// A double initialiser of shape `dims` (the classical heads compute in f64).
    pub fn doubles(&mut self, hint: &str, dims: &[usize], data: Vec<f64>) -> String {
        assert_eq!(dims.iter().product::<usize>(), data.len(), "{hint}: {dims:?} does not hold {} values", data.len());
        let name = self.fresh(hint);
        let mut t = TensorProto::new();
        t.name = name.clone();
        t.data_type = DataType::DOUBLE as i32;
        t.dims = dims.iter().map(|&d| d as i64).collect();
        t.raw_data = data.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.initializers.push(t);
        name
    }

    /// A one-value float initialiser (a scalar, broadcast by the elementwise ops).
    pub fn scalar(&mut self, hint: &str, v: f32) -> String {
        self.floats(hint, &[], vec![v])
    }

    /// A one-dimensional int64 initialiser (shapes, axes, indices).
    pub fn ints(&mut self, hint: &str, data: &[i64]) -> String {
        self.ints_shaped(hint, &[data.len()], data)
    }

    /// An int64 initialiser of shape `dims` (an empty `dims`: a scalar).
    pub fn ints_shaped(&mut self, hint: &str, dims: &[usize], data: &[i64]) -> String {
        assert_eq!(dims.iter().product::<usize>(), data.len(), "{hint}: {dims:?} does not hold {} values", data.len());
        let name = self.fresh(hint);
        let mut t = TensorProto::new();
        t.name = name.clone();
        t.data_type = DataType::INT64 as i32;
        t.dims = dims.iter().map(|&d| d as i64).collect();
        t.raw_data = data.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.initializers.push(t);
        name
    }

    /// Adds an `op` node with `n_out` outputs and returns their names.
    pub fn op_n(&mut self, op: &str, inputs: &[&str], attrs: Vec<Attr>, n_out: usize) -> Vec<String> {
        let outputs: Vec<String> = (0..n_out).map(|_| self.fresh(op)).collect();
        self.node(op, inputs, attrs, outputs.clone());
        outputs
    }

    /// Adds an `op` node with one output and returns its name.
    pub fn op(&mut self, op: &str, inputs: &[&str], attrs: Vec<Attr>) -> String {
        self.op_n(op, inputs, attrs, 1).remove(0)
    }

    /// Adds an `op` node whose one output gets `name` (a graph output).
    pub fn op_named(&mut self, op: &str, inputs: &[&str], attrs: Vec<Attr>, name: &str) {
        self.node(op, inputs, attrs, vec![name.to_string()]);
    }

    fn node(&mut self, op: &str, inputs: &[&str], attrs: Vec<Attr>, outputs: Vec<String>) {
        let mut n = NodeProto::new();
        n.name = format!("{op}_{}", self.nodes.len());
        n.op_type = op.into();
        n.input = inputs.iter().map(|s| s.to_string()).collect();
        n.output = outputs;
        n.attribute = attrs.into_iter().map(Attr::proto).collect();
        self.nodes.push(n);
    }

    /// Declares graph input `name` as int64 (a count per sample), not float.
    pub fn int64_input(&mut self, name: &str) {
        self.int64_inputs.push(name.to_string());
    }

    /// The finished graph with its typed inputs and outputs (float tensors, but the int64
    /// inputs declared).
    pub fn finish(self, name: &str, inputs: &[(String, Vec<Dim>)], outputs: &[(String, Vec<Dim>)]) -> GraphProto {
        let mut g = GraphProto::new();
        g.name = name.into();
        g.node = self.nodes;
        g.initializer = self.initializers;
        let elem = |n: &str| if self.int64_inputs.iter().any(|i| i == n) { DataType::INT64 } else { DataType::FLOAT };
        g.input = inputs.iter().map(|(n, d)| value_info(n, d, elem(n))).collect();
        g.output = outputs.iter().map(|(n, d)| value_info(n, d, DataType::FLOAT)).collect();
        g
    }
}

fn value_info(name: &str, dims: &[Dim], elem: DataType) -> ValueInfoProto {
    let mut shape = TensorShapeProto::new();
    shape.dim = dims
        .iter()
        .map(|d| {
            let mut dim = Dimension::new();
            dim.value = Some(match d {
                Dim::Fixed(n) => dimension::Value::DimValue(*n as i64),
                Dim::Named(s) => dimension::Value::DimParam(s.to_string()),
            });
            dim
        })
        .collect();
    let mut tensor = type_proto::Tensor::new();
    tensor.elem_type = elem as i32;
    tensor.shape = Some(shape).into();
    let mut ty = TypeProto::new();
    ty.value = Some(type_proto::Value::TensorType(tensor));
    let mut v = ValueInfoProto::new();
    v.name = name.into();
    v.type_ = Some(ty).into();
    v
}
