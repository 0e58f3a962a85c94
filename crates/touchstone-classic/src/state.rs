//! A fitted classical method as named arrays — kernels, dilations, biases, the head's weights,
//! the training series a KNN-DTW keeps — written as one safetensors file (`to_bytes`) and read
//! back exactly (`from_bytes`): every value is stored in the type it is computed in (f32, f64 or
//! u32), so a loaded model predicts bit for bit what the fitted one did.
//!
//! Why safetensors: a documented, length-prefixed format that numpy, PyTorch and every ONNX
//! toolchain read (`safetensors.numpy.load_file`), with no code in the file (unlike a pickle);
//! the `safetensors` crate writes the tensors sorted by name, so one state gives one byte string.

use std::collections::BTreeMap;
use touchstone_data::{DataError, Result};

/// The values of one named array.
#[derive(Debug, Clone, PartialEq)]
enum Values {
    F32(Vec<f32>),
    F64(Vec<f64>),
    U32(Vec<u32>),
}

/// Named arrays (flat, with a shape) that make up a fitted model.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct State {
    arrays: BTreeMap<String, (Vec<usize>, Values)>,
}

/// The most bytes a state file may hold (the largest here, a KNN-DTW over 100,000 series of
/// 1,000 × 6 steps, is 2.4 GB; a ROCKET of 10,000 kernels is under 1 MB).
pub const MAX_STATE_BYTES: u64 = 4 << 30;

impl State {
    /// An empty state.
    pub fn new() -> State {
        State::default()
    }

    fn put(&mut self, name: &str, shape: &[usize], values: Values, len: usize) {
        debug_assert_eq!(shape.iter().product::<usize>(), len, "{name}: shape {shape:?} does not hold {len} values");
        self.arrays.insert(name.to_string(), (shape.to_vec(), values));
    }

    /// Stores f32 values under `name` (a 1-D array).
    pub fn put_f32(&mut self, name: &str, v: Vec<f32>) {
        let n = v.len();
        self.put(name, &[n], Values::F32(v), n);
    }

    /// Stores f64 values under `name` with a shape (row-major).
    pub fn put_f64_shaped(&mut self, name: &str, shape: &[usize], v: Vec<f64>) {
        let n = v.len();
        self.put(name, shape, Values::F64(v), n);
    }

    /// Stores f64 values under `name` (a 1-D array).
    pub fn put_f64(&mut self, name: &str, v: Vec<f64>) {
        let n = v.len();
        self.put(name, &[n], Values::F64(v), n);
    }

    /// Stores f32 values under `name` with a shape (row-major).
    pub fn put_f32_shaped(&mut self, name: &str, shape: &[usize], v: Vec<f32>) {
        let n = v.len();
        self.put(name, shape, Values::F32(v), n);
    }

    /// Stores counts or indices under `name` (a 1-D array of u32).
    pub fn put_usize(&mut self, name: &str, v: impl IntoIterator<Item = usize>) {
        let v: Vec<u32> = v.into_iter().map(|x| u32::try_from(x).expect("counts and indices of a fitted model fit in u32")).collect();
        let n = v.len();
        self.put(name, &[n], Values::U32(v), n);
    }

    /// The names of the arrays, sorted.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.arrays.keys().map(String::as_str)
    }

    fn get(&self, name: &str) -> Result<&(Vec<usize>, Values)> {
        self.arrays.get(name).ok_or_else(|| DataError::invalid(format!("tensor `{name}`: missing")))
    }

    /// The shape of `name`.
    pub fn shape(&self, name: &str) -> Result<&[usize]> {
        Ok(&self.get(name)?.0)
    }

    /// The f32 array `name`.
    pub fn f32(&self, name: &str) -> Result<&[f32]> {
        match &self.get(name)?.1 {
            Values::F32(v) => Ok(v),
            other => Err(wrong_type(name, other, "F32")),
        }
    }

    /// The f64 array `name`.
    pub fn f64(&self, name: &str) -> Result<&[f64]> {
        match &self.get(name)?.1 {
            Values::F64(v) => Ok(v),
            other => Err(wrong_type(name, other, "F64")),
        }
    }

    /// The u32 array `name` as counts or indices.
    pub fn usizes(&self, name: &str) -> Result<Vec<usize>> {
        match &self.get(name)?.1 {
            Values::U32(v) => Ok(v.iter().map(|&x| x as usize).collect()),
            other => Err(wrong_type(name, other, "U32")),
        }
    }

    /// The f32 array `name`, which must hold `len` values (`what` says why, for the error).
    pub fn f32_len(&self, name: &str, len: usize, what: &str) -> Result<&[f32]> {
        let v = self.f32(name)?;
        expect_len(name, v.len(), len, what)?;
        Ok(v)
    }

    /// The f64 array `name`, which must hold `len` values.
    pub fn f64_len(&self, name: &str, len: usize, what: &str) -> Result<&[f64]> {
        let v = self.f64(name)?;
        expect_len(name, v.len(), len, what)?;
        Ok(v)
    }

    /// The u32 array `name`, which must hold `len` values.
    pub fn usizes_len(&self, name: &str, len: usize, what: &str) -> Result<Vec<usize>> {
        let v = self.usizes(name)?;
        expect_len(name, v.len(), len, what)?;
        Ok(v)
    }

    /// The single count stored under `name`.
    pub fn scalar(&self, name: &str) -> Result<usize> {
        Ok(self.usizes_len(name, 1, "one value")?[0])
    }

    /// The single f64 stored under `name`.
    pub fn scalar_f64(&self, name: &str) -> Result<f64> {
        Ok(self.f64_len(name, 1, "one value")?[0])
    }

    /// The safetensors bytes of this state (tensors sorted by name: one state, one byte string).
    pub fn to_bytes(&self) -> Vec<u8> {
        use safetensors::tensor::{Dtype, TensorView};
        let bytes: Vec<(&str, Dtype, &[usize], Vec<u8>)> = self
            .arrays
            .iter()
            .map(|(name, (shape, v))| {
                let (dtype, b) = match v {
                    Values::F32(v) => (Dtype::F32, v.iter().flat_map(|x| x.to_le_bytes()).collect()),
                    Values::F64(v) => (Dtype::F64, v.iter().flat_map(|x| x.to_le_bytes()).collect()),
                    Values::U32(v) => (Dtype::U32, v.iter().flat_map(|x| x.to_le_bytes()).collect()),
                };
                (name.as_str(), dtype, shape.as_slice(), b)
            })
            .collect();
        let views = bytes.iter().map(|(name, dtype, shape, b)| (*name, TensorView::new(*dtype, shape.to_vec(), b).expect("shape and bytes agree")));
        safetensors::serialize(views, None).expect("a state of u32 / f32 / f64 arrays serialises")
    }

    /// Reads a state written by [`to_bytes`](Self::to_bytes); an error says what is wrong (the
    /// caller names the file).
    pub fn from_bytes(bytes: &[u8]) -> Result<State> {
        use safetensors::tensor::{Dtype, SafeTensors};
        let st = SafeTensors::deserialize(bytes).map_err(|e| DataError::invalid(format!("not a safetensors file ({e})")))?;
        let mut state = State::new();
        for (name, view) in st.tensors() {
            let data = view.data();
            let values = match view.dtype() {
                Dtype::F32 => Values::F32(data.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes"))).collect()),
                Dtype::F64 => Values::F64(data.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes"))).collect()),
                Dtype::U32 => Values::U32(data.chunks_exact(4).map(|c| u32::from_le_bytes(c.try_into().expect("4 bytes"))).collect()),
                other => return Err(DataError::invalid(format!("tensor `{name}`: dtype {other:?}, expected F32, F64 or U32"))),
            };
            state.arrays.insert(name, (view.shape().to_vec(), values));
        }
        Ok(state)
    }
}

fn wrong_type(name: &str, got: &Values, want: &str) -> DataError {
    let got = match got {
        Values::F32(_) => "F32",
        Values::F64(_) => "F64",
        Values::U32(_) => "U32",
    };
    DataError::invalid(format!("tensor `{name}`: dtype {got}, expected {want}"))
}

/// `got` values where `want` are needed: an error naming the tensor.
pub fn expect_len(name: &str, got: usize, want: usize, what: &str) -> Result<()> {
    if got != want {
        return Err(DataError::invalid(format!("tensor `{name}`: {got} values, expected {want} ({what})")));
    }
    Ok(())
}

/// A stored value that must lie in `range`: an error naming the tensor and entry otherwise.
pub fn expect_in(name: &str, values: &[usize], range: std::ops::RangeInclusive<usize>) -> Result<()> {
    match values.iter().position(|v| !range.contains(v)) {
        Some(i) => Err(DataError::invalid(format!("tensor `{name}`[{i}]: {}, expected {} to {}", values[i], range.start(), range.end()))),
        None => Ok(()),
    }
}

/// Stored floats that must all be finite.
pub fn expect_finite<T: Copy + Into<f64>>(name: &str, values: &[T]) -> Result<()> {
    match values.iter().position(|&v| !v.into().is_finite()) {
        Some(i) => Err(DataError::invalid(format!("tensor `{name}`[{i}]: {}, expected a finite value", values[i].into()))),
        None => Ok(()),
    }
}

/// Splits `flat` into consecutive pieces of `sizes` (their sum already checked).
pub fn split_by<T: Clone>(flat: &[T], sizes: &[usize]) -> Vec<Vec<T>> {
    let mut at = 0;
    sizes
        .iter()
        .map(|&n| {
            let piece = flat[at..at + n].to_vec();
            at += n;
            piece
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_state_round_trips_exactly_and_names_what_is_wrong() {
        let mut st = State::new();
        st.put_f32("b.bias", vec![0.1, -3.5e-38, f32::MIN_POSITIVE]);
        st.put_f64_shaped("a.weights", &[2, 2], vec![1.0 / 3.0, 2.0, -0.0, 1e300]);
        st.put_usize("c.counts", [0, 7, u32::MAX as usize]);
        let bytes = st.to_bytes();
        assert_eq!(State::from_bytes(&bytes).unwrap(), st);
        assert_eq!(st.to_bytes(), bytes, "one state, one byte string");
        let back = State::from_bytes(&bytes).unwrap();
        assert_eq!(back.shape("a.weights").unwrap(), &[2, 2]);
        assert!(back.f32("a.weights").unwrap_err().to_string().contains("tensor `a.weights`: dtype F64, expected F32"));
        assert!(back.f32_len("b.bias", 4, "one per kernel").unwrap_err().to_string().contains("3 values, expected 4 (one per kernel)"));
        assert!(back.f32("nope").unwrap_err().to_string().contains("tensor `nope`: missing"));
        assert!(State::from_bytes(&bytes[..bytes.len() - 1]).unwrap_err().to_string().contains("not a safetensors file"));
        assert!(expect_in("k.len", &[7, 12], 7..=11).unwrap_err().to_string().contains("tensor `k.len`[1]: 12, expected 7 to 11"));
        assert_eq!(split_by(&[1, 2, 3, 4, 5], &[2, 0, 3]), vec![vec![1, 2], vec![], vec![3, 4, 5]]);
    }
}
