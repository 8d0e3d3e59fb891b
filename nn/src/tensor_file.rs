//! `.safetensors` files: the ecosystem's tensor format (Hugging Face's `safetensors`; PyTorch,
//! candle, JAX and numpy read and write it), for models and for datasets.
//!
//! A file is an 8-byte little-endian header length, a JSON header (each tensor's dtype, shape
//! and byte range, plus a string-to-string `__metadata__` map), then the raw little-endian
//! tensor bytes. The `safetensors` crate checks, before anything is allocated, that the
//! header fits in the file, that the byte ranges are contiguous and exactly the shapes' sizes
//! and that they end at the end of the file; a crafted header therefore never makes a load
//! allocate more than the file's own size.
//!
//! **Models.** [`save_module_safetensors`] writes a module's parameters under their delayrl
//! names (`trunk.layer0.weight`) with `format = delayrl-params`; a [`Linear`](crate::Linear)
//! weight is stored as delayrl holds it, `[d_in, d_out]`, which is the transpose of PyTorch's
//! `nn.Linear.weight` `[d_out, d_in]`. [`TensorFile`] reads any file (one written by PyTorch
//! included), so weights move both ways with a name map and that transpose
//! (nn/tests/safetensors.rs loads a PyTorch MLP and reproduces its outputs).
//!
//! Every write is atomic ([`write_atomic`]).

use std::collections::HashMap;
use std::path::Path;

use autograd::{Float, Tensor};
use safetensors::{Dtype, SafeTensors};

use crate::error::NnError;
use crate::module::Module;
use crate::serialize::write_atomic;

/// The `format` metadata value of a model file.
pub const MODEL_FORMAT: &str = "delayrl-params";

/// One tensor of a file: its dtype, shape and little-endian bytes.
#[derive(Clone, Debug, PartialEq)]
pub struct RawTensor {
    /// Element type as the file declares it (`F32`, `F64`, `U8`, ...).
    pub dtype: Dtype,
    /// Dimensions, outermost first.
    pub shape: Vec<usize>,
    /// The elements, row-major and little-endian: numel × the dtype's size in bytes.
    pub bytes: Vec<u8>,
}

impl RawTensor {
    /// An `F32` tensor of `shape` from row-major `values`; a length mismatch is not caught here
    /// but when the file is written ([`TensorFile::to_bytes`]).
    pub fn f32(shape: &[usize], values: &[f32]) -> Self {
        RawTensor {
            dtype: Dtype::F32,
            shape: shape.to_vec(),
            bytes: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        }
    }
    /// An `F64` tensor of `shape` from row-major `values`; a length mismatch is caught when the
    /// file is written.
    pub fn f64(shape: &[usize], values: &[f64]) -> Self {
        RawTensor {
            dtype: Dtype::F64,
            shape: shape.to_vec(),
            bytes: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        }
    }
    /// Flags as `U8` 0/1 (numpy `uint8`; D4RL's `terminals` / `timeouts`).
    pub fn flags(values: &[bool]) -> Self {
        RawTensor {
            dtype: Dtype::U8,
            shape: vec![values.len()],
            bytes: values.iter().map(|&b| b as u8).collect(),
        }
    }
    /// Number of elements, the product of the shape (1 for a scalar).
    pub fn numel(&self) -> usize {
        self.shape.iter().product()
    }
}

/// A whole `.safetensors` file in memory: tensors by name (sorted) and the metadata.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TensorFile {
    /// (name, tensor) pairs sorted by name; [`TensorFile::insert`] keeps them sorted.
    pub tensors: Vec<(String, RawTensor)>,
    /// The header's `__metadata__` string map (e.g. `format`, see [`MODEL_FORMAT`]); empty if
    /// the file has none.
    pub metadata: HashMap<String, String>,
}

impl TensorFile {
    /// An empty file: no tensors, no metadata.
    pub fn new() -> Self {
        TensorFile::default()
    }
    /// Adds `t` under `name`, replacing any tensor of that name, and keeps the list sorted.
    pub fn insert(&mut self, name: &str, t: RawTensor) {
        self.tensors.retain(|(n, _)| n != name);
        self.tensors.push((name.to_string(), t));
        self.tensors.sort_by(|a, b| a.0.cmp(&b.0));
    }
    /// Sets metadata `key` to `value`, replacing an earlier value.
    pub fn set_meta(&mut self, key: &str, value: impl Into<String>) {
        self.metadata.insert(key.to_string(), value.into());
    }
    /// Metadata value of `key`, if set.
    pub fn meta(&self, key: &str) -> Option<&str> {
        self.metadata.get(key).map(String::as_str)
    }
    /// The tensor named `name`, if present.
    pub fn get(&self, name: &str) -> Option<&RawTensor> {
        self.tensors.iter().find(|(n, _)| n == name).map(|(_, t)| t)
    }

    /// The file's bytes. Written here rather than by `safetensors::serialize`, whose
    /// metadata is a `HashMap` serialised in random order: tensors and metadata keys are
    /// sorted, so the same content always gives the same bytes (the loader is the crate's).
    pub fn to_bytes(&self) -> Result<Vec<u8>, String> {
        let mut header = serde_json::Map::new();
        if !self.metadata.is_empty() {
            let sorted: std::collections::BTreeMap<_, _> = self.metadata.iter().collect();
            header.insert(
                "__metadata__".into(),
                serde_json::to_value(sorted).map_err(|e| e.to_string())?,
            );
        }
        let mut offset = 0usize;
        for (name, t) in &self.tensors {
            if t.bytes.len() * 8 != t.numel() * t.dtype.bitsize() {
                return Err(format!(
                    "tensor `{name}`: {} bytes for shape {:?} of {:?}",
                    t.bytes.len(),
                    t.shape,
                    t.dtype
                ));
            }
            header.insert(
                name.clone(),
                serde_json::json!({
                    "dtype": t.dtype,
                    "shape": t.shape,
                    "data_offsets": [offset, offset + t.bytes.len()],
                }),
            );
            offset += t.bytes.len();
        }
        let mut json = serde_json::to_vec(&header).map_err(|e| e.to_string())?;
        // the data starts 8-byte aligned (the format's recommendation), padded with spaces
        while json.len() % 8 != 0 {
            json.push(b' ');
        }
        let mut out = Vec::with_capacity(8 + json.len() + offset);
        out.extend_from_slice(&(json.len() as u64).to_le_bytes());
        out.extend_from_slice(&json);
        for (_, t) in &self.tensors {
            out.extend_from_slice(&t.bytes);
        }
        Ok(out)
    }
    /// Writes the file atomically (temporary file + rename).
    pub fn save(&self, path: &Path) -> Result<(), NnError> {
        let bytes = self.to_bytes().map_err(|message| NnError::Io {
            path: path.display().to_string(),
            message,
        })?;
        write_atomic(path, &bytes)
    }
    /// Parses a file's bytes (every header check of the `safetensors` crate).
    pub fn from_bytes(bytes: &[u8], path: &str) -> Result<Self, NnError> {
        let parsed = SafeTensors::deserialize(bytes).map_err(|e| NnError::Corrupt {
            path: path.into(),
            message: format!("not a valid .safetensors file ({e})"),
        })?;
        let (_, header) = SafeTensors::read_metadata(bytes).expect("parsed above");
        let mut file = TensorFile {
            tensors: Vec::with_capacity(parsed.len()),
            metadata: header.metadata().clone().unwrap_or_default(),
        };
        for (name, view) in parsed.tensors() {
            file.tensors.push((
                name,
                RawTensor {
                    dtype: view.dtype(),
                    shape: view.shape().to_vec(),
                    bytes: view.data().to_vec(),
                },
            ));
        }
        file.tensors.sort_by(|a, b| a.0.cmp(&b.0));
        Ok(file)
    }
    /// Reads and parses `path`.
    pub fn load(path: &Path) -> Result<Self, NnError> {
        let p = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|e| NnError::Io {
            path: p.clone(),
            message: e.to_string(),
        })?;
        TensorFile::from_bytes(&bytes, &p)
    }

    /// Tensor `name` as f32 values with its shape; the dtype must be F32.
    pub fn f32(&self, name: &str, path: &str) -> Result<(Vec<usize>, Vec<f32>), NnError> {
        let t = self.require(name, Dtype::F32, path)?;
        let v = t
            .bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
            .collect();
        Ok((t.shape.clone(), v))
    }
    /// Tensor `name` as f64 values; the dtype must be F64.
    pub fn f64(&self, name: &str, path: &str) -> Result<(Vec<usize>, Vec<f64>), NnError> {
        let t = self.require(name, Dtype::F64, path)?;
        let v = t
            .bytes
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
            .collect();
        Ok((t.shape.clone(), v))
    }
    /// Tensor `name` as flags: U8 or BOOL, every value 0 or 1.
    pub fn flags(&self, name: &str, path: &str) -> Result<Vec<bool>, NnError> {
        let t = self.named(name, path)?;
        if !matches!(t.dtype, Dtype::U8 | Dtype::BOOL) || t.shape.len() != 1 {
            return Err(NnError::Format {
                path: path.into(),
                message: format!(
                    "tensor `{name}` is {:?} {:?}, expected a vector of U8 or BOOL flags",
                    t.dtype, t.shape
                ),
            });
        }
        t.bytes
            .iter()
            .enumerate()
            .map(|(i, &b)| match b {
                0 => Ok(false),
                1 => Ok(true),
                v => Err(NnError::Corrupt {
                    path: path.into(),
                    message: format!("`{name}`[{i}] = {v}, a flag must be 0 or 1"),
                }),
            })
            .collect()
    }
    fn named(&self, name: &str, path: &str) -> Result<&RawTensor, NnError> {
        self.get(name).ok_or_else(|| NnError::Format {
            path: path.into(),
            message: format!("has no tensor `{name}`"),
        })
    }
    fn require(&self, name: &str, dtype: Dtype, path: &str) -> Result<&RawTensor, NnError> {
        let t = self.named(name, path)?;
        if t.dtype != dtype {
            return Err(NnError::Format {
                path: path.into(),
                message: format!("tensor `{name}` is {:?}, expected {dtype:?}", t.dtype),
            });
        }
        Ok(t)
    }
}

fn dtype_of<T: Float>() -> Dtype {
    if T::NAME == "f64" {
        Dtype::F64
    } else {
        Dtype::F32
    }
}

/// `model`'s parameters as a tensor file (delayrl names and layouts), with `metadata`
/// (`format` and `dtype` are set here). Refuses NaN / ±inf.
pub fn module_tensor_file<T: Float, M: Module<T>>(
    model: &M,
    metadata: &[(&str, String)],
) -> Result<TensorFile, NnError> {
    let mut file = TensorFile::new();
    for (name, p) in model.named_params() {
        let data = p.value.data();
        if !data.iter().all(|v| v.is_finite()) {
            return Err(NnError::NonFinite { name });
        }
        let t = match dtype_of::<T>() {
            Dtype::F64 => RawTensor::f64(
                p.value.dims(),
                &data.iter().map(|v| v.to_f64()).collect::<Vec<_>>(),
            ),
            _ => RawTensor::f32(
                p.value.dims(),
                &data.iter().map(|v| v.to_f64() as f32).collect::<Vec<_>>(),
            ),
        };
        file.insert(&name, t);
    }
    for (k, v) in metadata {
        file.set_meta(k, v.clone());
    }
    file.set_meta("format", MODEL_FORMAT);
    file.set_meta("dtype", T::NAME);
    Ok(file)
}

/// Saves `model` to `path` as `.safetensors` (atomic).
pub fn save_module_safetensors<T: Float, M: Module<T>>(
    model: &M,
    path: &Path,
    metadata: &[(&str, String)],
) -> Result<(), NnError> {
    module_tensor_file(model, metadata)?.save(path)
}

/// Copies a tensor file's parameters into `model`: every parameter's name, dtype and shape
/// is checked first, and an extra tensor is an error, so a failed load changes nothing.
pub fn load_module_from<T: Float, M: Module<T>>(
    model: &mut M,
    file: &TensorFile,
    path: &str,
) -> Result<(), NnError> {
    let named: Vec<(String, Vec<usize>)> = model
        .named_params()
        .into_iter()
        .map(|(n, p)| (n, p.value.dims().to_vec()))
        .collect();
    let mut values = Vec::with_capacity(named.len());
    for (name, dims) in &named {
        let Some(t) = file.get(name) else {
            return Err(NnError::Mismatch {
                name: name.clone(),
                expected: format!("a tensor {dims:?}"),
                found: format!("nothing: {path} has no tensor `{name}`"),
            });
        };
        if t.shape != *dims {
            return Err(NnError::Mismatch {
                name: name.clone(),
                expected: format!("shape {dims:?}"),
                found: format!("shape {:?} in {path}", t.shape),
            });
        }
        let v: Vec<T> = values_as(file, name, path)?;
        if !v.iter().all(|x| x.is_finite()) {
            return Err(NnError::Corrupt {
                path: path.into(),
                message: format!("tensor `{name}` holds NaN or infinity"),
            });
        }
        values.push(v);
    }
    if let Some((extra, _)) = file
        .tensors
        .iter()
        .find(|(n, _)| !named.iter().any(|(m, _)| m == n))
    {
        return Err(NnError::Mismatch {
            name: extra.clone(),
            expected: "no such parameter in the model".into(),
            found: format!("a tensor `{extra}` in {path}"),
        });
    }
    let mut k = 0;
    model.visit_mut(&mut |p| {
        p.value.data_mut().copy_from_slice(&values[k]);
        k += 1;
    });
    Ok(())
}

/// Loads a file written by [`save_module_safetensors`] into `model` (checked as
/// [`load_module_from`]); returns the file's metadata.
pub fn load_module_safetensors<T: Float, M: Module<T>>(
    model: &mut M,
    path: &Path,
) -> Result<HashMap<String, String>, NnError> {
    let file = TensorFile::load(path)?;
    load_module_from(model, &file, &path.display().to_string())?;
    Ok(file.metadata)
}

/// Tensor `name` of `file` (F32 or F64) as values of type `T`.
fn values_as<T: Float>(file: &TensorFile, name: &str, path: &str) -> Result<Vec<T>, NnError> {
    let t = file.named(name, path)?;
    Ok(match t.dtype {
        Dtype::F32 => file
            .f32(name, path)?
            .1
            .iter()
            .map(|&x| T::from_f64(x as f64))
            .collect(),
        Dtype::F64 => file
            .f64(name, path)?
            .1
            .iter()
            .map(|&x| T::from_f64(x))
            .collect(),
        other => {
            return Err(NnError::Format {
                path: path.into(),
                message: format!("tensor `{name}` is {other:?}, expected F32 or F64"),
            });
        }
    })
}

/// A tensor of `file` as a delayrl tensor of element type `T` (F32 or F64 in the file).
pub fn tensor_from<T: Float>(
    file: &TensorFile,
    name: &str,
    path: &str,
) -> Result<Tensor<T>, NnError> {
    let v: Vec<T> = values_as(file, name, path)?;
    let t = file.named(name, path)?;
    Ok(Tensor::from_vec(t.shape.clone(), v))
}
