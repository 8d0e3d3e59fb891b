//! The belief methods' tables (algorithms.md §13, §14, §16) on the delayed-walker grid
//! (walkers.rs):
//!
//! - `vdpo-mujoco`: the VDPO table — the AD-RL columns plus VDPO, normalised, Δ 5/25/50;
//! - `vdpo-steps`: its sample efficiency at Δ = 5, steps until the return reaches Ret_df;
//! - `dfbt-deterministic` / `dfbt-stochastic`: the DFBT-SAC tables, Δ 8/32/128 constant or
//!   U(1, k), with their pipeline as cells (datasets → beliefs → learners). DATS and
//!   D-Dreamer are not implemented; their columns say so.

use super::adrl::MUJOCO_METHODS;
use super::grid::{Cell, CellOutcome, GridOptions};
use super::table::ReproTable;
use super::walkers::{self, Beliefs, Method, WalkerGrid};
use crate::RlError;

const VDPO_METHODS: &[Method] = &[
    MUJOCO_METHODS[0],
    MUJOCO_METHODS[1],
    MUJOCO_METHODS[2],
    MUJOCO_METHODS[3],
    MUJOCO_METHODS[4],
    Method {
        name: "VDPO",
        algo: Some("vdpo"),
        paper: "VDPO (ours)",
    },
];

const VDPO_NOTE: &str = "Paper figures: the VDPO tables of the slides 'Reinforcement Learning in Time-delay System' (rl/data/paper-tables/vdpo_mujoco_v4_*.json; the AD-RL columns are the AD-RL table's, cell for cell); the slides do not define the normalisation or the seeds; the budget is 1M steps.";

static VDPO_MUJOCO: WalkerGrid = WalkerGrid {
    name: "vdpo-mujoco",
    title: "VDPO table: normalised return on delayed MuJoCo-v4 tasks, Δ = 5, 25, 50",
    methods: VDPO_METHODS,
    delays: &[5, 25, 50],
    quick_delays: &[5],
    stochastic: false,
    version: "-v4",
    paper: include_str!("../../data/paper-tables/vdpo_mujoco_v4_normalized_delays_5_25_50.json"),
    paper_note: VDPO_NOTE,
    beliefs: None,
};

static VDPO_STEPS: WalkerGrid = WalkerGrid {
    name: "vdpo-steps",
    title: "VDPO table: environment steps (millions) until the return reaches Ret_df, Δ = 5",
    methods: VDPO_METHODS,
    delays: &[5],
    quick_delays: &[5],
    stochastic: false,
    version: "-v4",
    paper: include_str!(
        "../../data/paper-tables/vdpo_mujoco_v4_steps_to_delay_free_return_delay5.json"
    ),
    paper_note: VDPO_NOTE,
    beliefs: None,
};

const DFBT_METHODS: &[Method] = &[
    MUJOCO_METHODS[0],
    MUJOCO_METHODS[3],
    Method {
        name: "AD-SAC",
        algo: Some("ad-sac"),
        paper: "ADRL",
    },
    Method {
        name: "DATS",
        algo: None,
        paper: "DATS",
    },
    Method {
        name: "D-Dreamer",
        algo: None,
        paper: "D-Dreamer",
    },
    Method {
        name: "D-SAC",
        algo: Some("d-sac"),
        paper: "D-SAC",
    },
    Method {
        name: "DFBT-SAC",
        algo: Some("dfbt-sac"),
        paper: "DFBT-SAC (ours)",
    },
];

const DFBT_NOTE: &str = "Paper figures: the DFBT-SAC tables of the slides 'Reinforcement Learning in Time-delay System' (rl/data/paper-tables/dfbt_sac_mujoco_v2_*.json), on MuJoCo -v2 tasks with D4RL v2 data for the beliefs; the slides state neither the normalisation, the budget nor the seeds: the paper's numbers are a reference for the ordering, not for the values. Our datasets follow D4RL's recipe on our walkers (delayrl dataset make).";

const DFBT_BELIEFS: Beliefs = Beliefs {
    dataset_steps: 1_000_000,
    quick_dataset_steps: 5_000,
};

static DFBT_DETERMINISTIC: WalkerGrid = WalkerGrid {
    name: "dfbt-deterministic",
    title: "DFBT-SAC table: normalised return on delayed MuJoCo tasks, constant Δ = 8, 32, 128",
    methods: DFBT_METHODS,
    delays: &[8, 32, 128],
    quick_delays: &[8],
    stochastic: false,
    version: "-v2",
    paper: include_str!("../../data/paper-tables/dfbt_sac_mujoco_v2_deterministic_delays.json"),
    paper_note: DFBT_NOTE,
    beliefs: Some(DFBT_BELIEFS),
};

static DFBT_STOCHASTIC: WalkerGrid = WalkerGrid {
    name: "dfbt-stochastic",
    title: "DFBT-SAC table: normalised return on delayed MuJoCo tasks, Δ ~ U(1, k), k = 8, 32, 128",
    methods: DFBT_METHODS,
    delays: &[8, 32, 128],
    quick_delays: &[8],
    stochastic: true,
    version: "-v2",
    paper: include_str!("../../data/paper-tables/dfbt_sac_mujoco_v2_stochastic_delays.json"),
    paper_note: DFBT_NOTE,
    beliefs: Some(DFBT_BELIEFS),
};

/// The `vdpo-mujoco` grid: the AD-RL methods and VDPO × hopper, walker2d, halfcheetah ×
/// Δ 5/25/50, with the delay-free SAC runs that normalise them.
pub fn vdpo_mujoco_cells(opts: &GridOptions) -> Result<Vec<Cell>, RlError> {
    walkers::cells(&VDPO_MUJOCO, opts)
}
/// The `vdpo-mujoco` table: normalised scores beside the VDPO slides' numbers.
pub fn vdpo_mujoco_table(opts: &GridOptions, outs: &[CellOutcome]) -> Result<ReproTable, RlError> {
    walkers::table(&VDPO_MUJOCO, opts, outs)
}
/// The `vdpo-steps` grid: the `vdpo-mujoco` methods at Δ = 5 with the delay-free SAC runs
/// (Ret_df).
pub fn vdpo_steps_cells(opts: &GridOptions) -> Result<Vec<Cell>, RlError> {
    walkers::cells(&VDPO_STEPS, opts)
}
/// The `vdpo-steps` table: environment steps until each method's evaluated return first
/// reaches delay-free SAC's (Ret_df), in millions.
pub fn vdpo_steps_table(opts: &GridOptions, outs: &[CellOutcome]) -> Result<ReproTable, RlError> {
    walkers::steps_table(&VDPO_STEPS, opts, outs)
}
/// The `dfbt-deterministic` grid: A-SAC, BPQL, AD-SAC, D-SAC, DFBT-SAC × walkers × constant
/// Δ 8/32/128, with the pipeline the belief methods read (a medium SAC run, the datasets,
/// one belief of each kind per delay) as earlier phases.
pub fn dfbt_deterministic_cells(opts: &GridOptions) -> Result<Vec<Cell>, RlError> {
    walkers::cells(&DFBT_DETERMINISTIC, opts)
}
/// The `dfbt-deterministic` table: normalised scores beside the DFBT-SAC slides' (DATS and
/// D-Dreamer columns marked not implemented).
pub fn dfbt_deterministic_table(
    opts: &GridOptions,
    outs: &[CellOutcome],
) -> Result<ReproTable, RlError> {
    walkers::table(&DFBT_DETERMINISTIC, opts, outs)
}
/// The `dfbt-stochastic` grid: the DFBT-SAC grid under stochastic delays Δ ~ U(1, k),
/// k = 8/32/128.
pub fn dfbt_stochastic_cells(opts: &GridOptions) -> Result<Vec<Cell>, RlError> {
    walkers::cells(&DFBT_STOCHASTIC, opts)
}
/// The `dfbt-stochastic` table: normalised scores beside the DFBT-SAC slides'.
pub fn dfbt_stochastic_table(
    opts: &GridOptions,
    outs: &[CellOutcome],
) -> Result<ReproTable, RlError> {
    walkers::table(&DFBT_STOCHASTIC, opts, outs)
}
