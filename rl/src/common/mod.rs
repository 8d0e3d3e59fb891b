//! Parts shared by the algorithms: SAC's actor, critics, temperature and losses; the DQN
//! family's Q-networks, TD losses and schedules.

pub mod ensemble;
pub mod offline;
pub mod q;
pub mod sac;
pub mod sunrise;

use std::path::Path;

use nn::{Adam, Module};

use crate::RlError;

/// Writes a network as `{name}.json` in `dir` (nn's checked JSON format).
pub fn save_net<M: Module>(dir: &Path, name: &str, net: &M) -> Result<(), RlError> {
    nn::save_module(net, &dir.join(format!("{name}.json"))).map_err(RlError::from)
}

/// Reads `{name}.json` into `net`, checking every parameter's name and shape.
pub fn load_net<M: Module>(dir: &Path, name: &str, net: &mut M) -> Result<(), RlError> {
    nn::load_module(net, &dir.join(format!("{name}.json"))).map_err(RlError::from)
}

/// Writes an optimiser's state as `{name}.json`.
pub fn save_opt(dir: &Path, name: &str, opt: &Adam) -> Result<(), RlError> {
    nn::save_json(opt, &dir.join(format!("{name}.json"))).map_err(RlError::from)
}

/// Reads an optimiser's state from `{name}.json`, checking that it fits `net`.
pub fn load_opt<M: Module>(dir: &Path, name: &str, net: &M) -> Result<Adam, RlError> {
    let opt: Adam = nn::load_json(&dir.join(format!("{name}.json")))?;
    opt.check_compatible(net)?;
    Ok(opt)
}
