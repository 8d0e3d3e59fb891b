//! Helpers shared by the planar-simulator tests (each test binary uses some of them).
#![allow(dead_code)]

use envs::planar::{Model, robots};
use serde_json::Value;

/// The three MuJoCo robots by their fixture names.
pub const ROBOTS: [&str; 3] = ["hopper", "walker2d", "half_cheetah"];

pub fn robot(name: &str) -> Model {
    match name {
        "hopper" => robots::hopper(),
        "walker2d" => robots::walker2d(),
        "half_cheetah" => robots::half_cheetah(),
        _ => unreachable!("no robot {name}"),
    }
}

/// A JSON array of numbers.
pub fn vec_of(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}
