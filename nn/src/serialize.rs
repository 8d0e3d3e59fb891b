//! Save/load: versioned JSON files of named tensors, and atomic writes.
//!
//! A parameter file is `{"format": "delayrl-params", "version": 1, "dtype": "f32",
//! "tensors": [{"name": "layer0.weight", "tensor": {"shape": [..], "data": [..]}}, ..]}`.
//! Loading checks the header, then every name and shape against the model **before**
//! touching it, and reports the first mismatch by name: a failed load changes nothing.
//! Every write goes to a temporary file in the same folder and is renamed into place, so a
//! crash never leaves a half-written file. serde_json writes f32 and f64 in shortest
//! round-trip form, so save → load is bit-identical.

use std::fs;
use std::path::Path;

use autograd::{Float, Tensor};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::error::NnError;
use crate::module::Module;

/// The `format` header of a parameter file; loading refuses any other.
pub const PARAMS_FORMAT: &str = "delayrl-params";
/// The format version this build writes, and the only one it reads.
pub const PARAMS_VERSION: u32 = 1;

/// One entry of a [`ParamsFile`]: a parameter's dotted name and its values.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct NamedTensor<T: Float> {
    /// Dotted name from [`Module::visit_named`], e.g. `layer0.weight`.
    pub name: String,
    /// The parameter's shape and values.
    pub tensor: Tensor<T>,
}

/// A model's parameters by name, in visit order (a "state dict").
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct ParamsFile<T: Float = f32> {
    /// [`PARAMS_FORMAT`] in a valid file.
    pub format: String,
    /// Format version; this build reads only [`PARAMS_VERSION`].
    pub version: u32,
    /// Element type of every tensor, `f32` or `f64` (`Float::NAME`); loading into a model of
    /// the other type fails.
    pub dtype: String,
    /// Every parameter, in the model's visit order.
    pub tensors: Vec<NamedTensor<T>>,
}

impl<T: Float> ParamsFile<T> {
    /// A copy of `model`'s parameters; fails on NaN/inf (JSON cannot hold them).
    pub fn from_module<M: Module<T>>(model: &M) -> Result<Self, NnError> {
        let mut tensors = Vec::new();
        for (name, p) in model.named_params() {
            if !p.value.data().iter().all(|v| v.is_finite()) {
                return Err(NnError::NonFinite { name });
            }
            tensors.push(NamedTensor {
                name,
                tensor: p.value.clone(),
            });
        }
        Ok(ParamsFile {
            format: PARAMS_FORMAT.into(),
            version: PARAMS_VERSION,
            dtype: T::NAME.into(),
            tensors,
        })
    }

    /// Checks names and shapes against `model`, then copies the values in. On any mismatch
    /// the model is left untouched and the first mismatch is reported by name.
    pub fn load_into<M: Module<T>>(&self, model: &mut M, path: &str) -> Result<(), NnError> {
        if self.format != PARAMS_FORMAT {
            return Err(NnError::Format {
                path: path.into(),
                message: format!(
                    "not a parameter file (format `{}`, expected `{PARAMS_FORMAT}`)",
                    self.format
                ),
            });
        }
        if self.version != PARAMS_VERSION {
            return Err(NnError::Format {
                path: path.into(),
                message: format!(
                    "format version {} is not supported (this build reads {PARAMS_VERSION})",
                    self.version
                ),
            });
        }
        if self.dtype != T::NAME {
            return Err(NnError::Format {
                path: path.into(),
                message: format!("holds {} parameters, the model is {}", self.dtype, T::NAME),
            });
        }
        let named = model.named_params();
        for (k, (name, p)) in named.iter().enumerate() {
            let Some(saved) = self.tensors.get(k) else {
                return Err(NnError::Mismatch {
                    name: name.clone(),
                    expected: format!("a tensor {}", p.value.shape()),
                    found: "nothing (file has fewer parameters)".into(),
                });
            };
            if saved.name != *name {
                return Err(NnError::Mismatch {
                    name: name.clone(),
                    expected: format!("parameter `{name}`"),
                    found: format!("`{}` at position {k}", saved.name),
                });
            }
            if saved.tensor.shape() != p.value.shape() {
                return Err(NnError::Mismatch {
                    name: name.clone(),
                    expected: format!("shape {}", p.value.shape()),
                    found: format!("shape {}", saved.tensor.shape()),
                });
            }
        }
        if self.tensors.len() > named.len() {
            let extra = &self.tensors[named.len()].name;
            return Err(NnError::Mismatch {
                name: extra.clone(),
                expected: "no such parameter in the model".into(),
                found: format!(
                    "{} parameters in the file, {} in the model",
                    self.tensors.len(),
                    named.len()
                ),
            });
        }
        let mut k = 0;
        model.visit_mut(&mut |p| {
            p.value
                .data_mut()
                .copy_from_slice(self.tensors[k].tensor.data());
            k += 1;
        });
        Ok(())
    }
}

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, synced, then
/// renamed over `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), NnError> {
    let io = |e: std::io::Error| NnError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let name = path.file_name().ok_or_else(|| NnError::Io {
        path: path.display().to_string(),
        message: "not a file path".into(),
    })?;
    let tmp = path.with_file_name(format!(
        ".{}.tmp{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| {
        use std::io::Write;
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result.map_err(io)
}

/// Serialises `value` as JSON to `path`, atomically.
pub fn save_json<S: Serialize>(value: &S, path: &Path) -> Result<(), NnError> {
    let bytes = serde_json::to_vec(value).map_err(|e| NnError::Io {
        path: path.display().to_string(),
        message: format!("cannot serialise: {e}"),
    })?;
    write_atomic(path, &bytes)
}

/// Reads JSON from `path`; a truncated or corrupt file is an `NnError::Corrupt`.
pub fn load_json<D: DeserializeOwned>(path: &Path) -> Result<D, NnError> {
    let p = path.display().to_string();
    let bytes = fs::read(path).map_err(|e| NnError::Io {
        path: p.clone(),
        message: e.to_string(),
    })?;
    serde_json::from_slice(&bytes).map_err(|e| NnError::Corrupt {
        path: p,
        message: e.to_string(),
    })
}

/// Saves `model`'s parameters to `path` (atomic, versioned).
pub fn save_module<T: Float, M: Module<T>>(model: &M, path: &Path) -> Result<(), NnError> {
    save_json(&ParamsFile::from_module(model)?, path)
}

/// Loads parameters saved by `save_module` into `model`, checking every name and shape first.
pub fn load_module<T: Float, M: Module<T>>(model: &mut M, path: &Path) -> Result<(), NnError> {
    let file: ParamsFile<T> = load_json(path)?;
    file.load_into(model, &path.display().to_string())
}
