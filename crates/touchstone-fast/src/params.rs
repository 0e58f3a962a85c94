//! A burn network's tensors as one flat `f32` vector, in the order burn visits them, with each
//! tensor's path (`Haptr.encoder.layers.0.mha.query.weight`): what the fast training engine
//! updates, and how its weights go back into the burn module that is saved, evaluated and
//! resumed. BatchNorm running statistics are slots too (not trainable).

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::tensor::{Tensor, TensorData};
use touchstone_nn::Classifier;
use touchstone_nn::{ModelError, Result};

/// One tensor of the network inside [`FlatParams::values`].
#[derive(Debug, Clone, PartialEq)]
pub struct Slot {
    /// The tensor's path in the module tree (`encoder.layers.0.mha.query.weight`).
    pub path: String,
    /// Its shape.
    pub shape: Vec<usize>,
    /// Where its values start in [`FlatParams::values`].
    pub offset: usize,
    /// Its number of values.
    pub len: usize,
    /// False for BatchNorm's running mean and variance (state, not weights).
    pub trainable: bool,
}

/// Every float tensor of a network, concatenated.
#[derive(Debug, Clone, PartialEq)]
pub struct FlatParams {
    /// Every tensor, in the module's visit order.
    pub slots: Vec<Slot>,
    /// Every tensor's values, concatenated.
    pub values: Vec<f32>,
}

#[derive(Default)]
struct Collect {
    path: Vec<String>,
    flat: Option<FlatParams>,
}

impl ModuleVisitor for Collect {
    fn enter_module(&mut self, name: &str, _container: &str) {
        self.path.push(name.to_string());
    }
    fn exit_module(&mut self, _name: &str, _container: &str) {
        self.path.pop();
    }
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let t = param.val();
        let shape = t.dims().to_vec();
        let data: Vec<f32> = t.into_data().iter::<f32>().collect();
        let flat = self.flat.get_or_insert_with(|| FlatParams { slots: Vec::new(), values: Vec::new() });
        let path = self.path.join(".");
        let trainable = !(path.ends_with("running_mean") || path.ends_with("running_var"));
        flat.slots.push(Slot { path, shape, offset: flat.values.len(), len: data.len(), trainable });
        flat.values.extend_from_slice(&data);
    }
}

struct Replace<'a> {
    flat: &'a FlatParams,
    next: usize,
}

impl ModuleMapper for Replace<'_> {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let slot = &self.flat.slots[self.next];
        self.next += 1;
        let (id, old, _) = param.consume();
        let (device, grad) = (old.device(), old.is_require_grad());
        let dims: [usize; D] = old.dims();
        let mut t = Tensor::<D>::from_data(TensorData::new(self.flat.values[slot.offset..slot.offset + slot.len].to_vec(), dims), &device);
        if grad {
            t = t.require_grad();
        }
        Param::initialized(id, t)
    }
}

impl FlatParams {
    /// Every float tensor of `net`, in visit order.
    pub fn of(net: &Classifier) -> FlatParams {
        let mut c = Collect::default();
        net.visit(&mut c);
        c.flat.unwrap_or(FlatParams { slots: Vec::new(), values: Vec::new() })
    }

    /// `net` with every tensor replaced by this vector's values (ids kept). `net` must be the
    /// architecture these values were read from.
    pub fn write_into(&self, net: Classifier) -> Classifier {
        let mut r = Replace { flat: self, next: 0 };
        net.map(&mut r)
    }

    /// The slot at `path`, or an error naming it.
    pub fn slot(&self, path: &str) -> Result<&Slot> {
        self.slots.iter().find(|s| s.path == path).ok_or_else(|| ModelError::Invalid(format!("the network has no tensor {path}")))
    }

    /// The values of the tensor at `path`, or an error naming it.
    pub fn get(&self, path: &str) -> Result<&[f32]> {
        let s = self.slot(path)?;
        Ok(&self.values[s.offset..s.offset + s.len])
    }
}
