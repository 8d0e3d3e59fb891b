//! The layer library every algorithm is written in, on the `autograd` engine.
//!
//! - A module is plain data owning its [`Param`](autograd::Param)s plus a `forward` on the
//!   per-step graph; [`Module`] visits its parameters in a fixed order with stable names
//!   (`critic1.layer0.weight`). `clone()` gives a target network (fresh parameter ids);
//!   [`soft_update`] / [`hard_update`] are one call each.
//! - Layers: [`Linear`], [`Mlp`], [`LayerNorm`], [`Embedding`], [`Dropout`],
//!   [`MultiHeadAttention`], [`EncoderBlock`] / [`TransformerEncoder`] (pre-LN), positional
//!   encodings, [`GruCell`]; [`EnsembleLinear`] / [`EnsembleMlp`] for N members in one call.
//! - Policy heads in [`heads`]: categorical, diagonal Gaussian, tanh-squashed Gaussian.
//! - The f64 gradient check ([`gradcheck`]): the suite's harness, for a user's own ops, losses
//!   and modules.
//! - Initialisers ([`Init`]), optimisers ([`optim`]), save/load ([`serialize`]: checked JSON; [`tensor_file`]: `.safetensors`).
#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod attention;
pub mod embedding;
pub mod ensemble;
pub mod error;
pub mod gradcheck;
pub mod gru;
pub mod heads;
pub mod init;
pub mod layer_norm;
pub mod linear;
pub mod mlp;
pub mod module;
pub mod optim;
pub mod polyak;
pub mod serialize;
pub mod tensor_file;
pub mod transformer;

pub use attention::{AttentionMask, MultiHeadAttention};
pub use autograd::Float;
pub use embedding::{Dropout, Embedding, LearnedPositions, sinusoidal_positions};
pub use ensemble::{EnsembleLinear, EnsembleMlp};
pub use error::NnError;
pub use gru::GruCell;
pub use heads::{LogStd, TanhGaussian};
pub use init::Init;
pub use layer_norm::LayerNorm;
pub use linear::{Activation, Linear};
pub use mlp::{Mlp, MlpConfig};
pub use module::Module;
pub use optim::{Adam, AdamConfig, LrSchedule, Optimizer, RmsProp, RmsPropConfig, Sgd, SgdConfig};
pub use polyak::{hard_update, soft_update};
pub use serialize::{load_json, load_module, save_json, save_module, write_atomic};
pub use tensor_file::{
    RawTensor, TensorFile, load_module_from, load_module_safetensors, save_module_safetensors,
};
pub use transformer::{BlockConfig, EncoderBlock, TransformerEncoder};
