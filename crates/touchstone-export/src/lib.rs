//! Models that leave Touchstone: a trained model folder exported as an ONNX graph that other
//! runtimes (ONNX Runtime, TensorRT, OpenVINO, a C++ ROS node) run on raw sensor rows, or as
//! safetensors weights in the reference PyTorch layout ([`pytorch`]).
//!
//! The graph is built with `onnx-protobuf`'s message types (the ONNX `.proto` compiled by
//! rust-protobuf and kept current with ONNX's IR): burn-onnx 0.22's exporter lowers no
//! Transpose, Softmax, LayerNorm or Erf, which every HAPTR layer needs, and the other ONNX
//! crates only import. Each burn layer becomes the ONNX nodes that compute what its inference
//! `forward` computes ([`layers`]); each family is composed from them in [`onnx`].
// Every dependency is used (checked here for normal dependencies; dev-dependencies by the tests).
#![cfg_attr(not(test), deny(unused_crate_dependencies))]
// Every public item is documented (the docs are the API reference: docs.rs, `cargo doc`).
#![deny(missing_docs)]

pub mod classical;
pub mod graph;
pub mod layers;
pub mod onnx;
pub mod pytorch;

pub use onnx::{onnx_model, Batch, OnnxSummary};
// Pinned for onnx-protobuf's generated code (see Cargo.toml), used only through it.
use protobuf as _;
use std::path::Path;
use touchstone_models::AnyModel;

/// An export format of `touchstone export --format`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// One ONNX graph (opset [`onnx::OPSET`]), standardiser included.
    Onnx,
    /// The weights as safetensors, named and laid out as the reference PyTorch module's
    /// `state_dict` (HAPTR / HAPTR2).
    Safetensors,
}

impl Format {
    /// `onnx`, or an error naming the flag.
    pub fn parse(s: &str) -> Result<Format, String> {
        match s {
            "onnx" => Ok(Format::Onnx),
            "safetensors" => Ok(Format::Safetensors),
            other => Err(format!("--format `{other}`: expected onnx or safetensors")),
        }
    }
}

/// Exports the model folder `model_dir` to `out`, written atomically (a temporary file renamed
/// into place: a crash leaves no partial file under `out`'s name). A classical folder, a damaged
/// folder or a model this format cannot hold is refused in one line before anything is written.
/// Returns what was written: the [`OnnxSummary`], or for safetensors the model, the tensor
/// names and the size.
pub fn export(model_dir: &Path, format: Format, batch: Batch, out: &Path) -> Result<serde_json::Value, String> {
    let model = match AnyModel::load(model_dir).map_err(|e| e.to_string())? {
        AnyModel::Deep(m) => m,
        AnyModel::Classical(m) => {
            if format != Format::Onnx {
                return Err(format!(
                    "export: {}: `{}` is a classical method; --format safetensors holds the deep models' weights (use --format onnx)",
                    model_dir.display(),
                    m.manifest.model
                ));
            }
            let (bytes, summary) = classical::classical_onnx_model(&m, batch)?;
            touchstone_data::io::write_atomic(out, &bytes).map_err(|e| e.to_string())?;
            return Ok(serde_json::to_value(summary).expect("plain values serialise"));
        }
    };
    let (bytes, summary) = match format {
        Format::Onnx => {
            let (bytes, summary) = onnx_model(&model, batch)?;
            (bytes, serde_json::to_value(summary).expect("plain values serialise"))
        }
        Format::Safetensors => {
            let bytes = pytorch::safetensors_model(&model)?;
            let names = safetensors::SafeTensors::deserialize(&bytes).map_err(|e| e.to_string())?.names().len();
            let summary = serde_json::json!({"model": model.manifest.model, "format": "safetensors", "tensors": names, "bytes": bytes.len()});
            (bytes, summary)
        }
    };
    touchstone_data::io::write_atomic(out, &bytes).map_err(|e| e.to_string())?;
    Ok(summary)
}

/// What a model folder's ONNX graph would read and write (`touchstone inspect-model DIR`), built
/// in memory and not written; or, for an `.onnx` file, what the file declares: its opset,
/// inputs and outputs with their shapes, and its `metadata_props`. A folder that cannot be
/// exported is described with `exportable: false` and the reason.
pub fn inspect(path: &Path) -> Result<serde_json::Value, String> {
    if path.is_file() {
        return inspect_file(path);
    }
    let exported = match AnyModel::load(path).map_err(|e| e.to_string())? {
        AnyModel::Deep(m) => onnx_model(&m, Batch::Dynamic).map(|(_, s)| s),
        AnyModel::Classical(m) => classical::classical_onnx_model(&m, Batch::Dynamic).map(|(_, s)| s),
    };
    Ok(match exported {
        Ok(summary) => {
            let mut v = serde_json::to_value(summary).expect("plain values serialise");
            v["exportable"] = true.into();
            v
        }
        Err(why) => serde_json::json!({"folder": path, "exportable": false, "why": why}),
    })
}

fn inspect_file(path: &Path) -> Result<serde_json::Value, String> {
    use onnx_protobuf::tensor_shape_proto::dimension::Value as DimValue;
    use onnx_protobuf::Message;
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let model = onnx_protobuf::ModelProto::parse_from_bytes(&bytes).map_err(|e| format!("{}: not an ONNX model: {e}", path.display()))?;
    let values = |v: &[onnx_protobuf::ValueInfoProto]| -> Vec<(String, Vec<String>)> {
        v.iter()
            .map(|vi| {
                let dims = match &vi.type_.value {
                    Some(onnx_protobuf::type_proto::Value::TensorType(t)) => t
                        .shape
                        .dim
                        .iter()
                        .map(|d| match &d.value {
                            Some(DimValue::DimValue(n)) => n.to_string(),
                            Some(DimValue::DimParam(s)) => s.clone(),
                            _ => "?".to_string(),
                        })
                        .collect(),
                    _ => Vec::new(),
                };
                (vi.name.clone(), dims)
            })
            .collect()
    };
    let metadata: serde_json::Map<String, serde_json::Value> =
        model.metadata_props.iter().map(|e| (e.key.clone(), serde_json::Value::String(e.value.clone()))).collect();
    Ok(serde_json::json!({
        "file": path,
        "opset": model.opset_import.first().map(|o| o.version),
        "producer": format!("{} {}", model.producer_name, model.producer_version),
        "inputs": values(&model.graph.input),
        "outputs": values(&model.graph.output),
        "nodes": model.graph.node.len(),
        "metadata": metadata,
        "bytes": bytes.len(),
    }))
}

/// serde_json text of a plain value (metadata entries).
pub(crate) fn json<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_string(v).expect("plain values serialise")
}
