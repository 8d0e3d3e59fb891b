//! The AD-RL reproductions (Wu et al., ICML 2024; algorithms.md §12, §0.3):
//!
//! - `adrl-toy`: the tabular study on the toy MDPs (§12.1): A-QL and AD-QL (Δτ = 0, 5) at
//!   Δ = 10, 100 seeds, deterministic (100 episodes) and stochastic (1,000 episodes), plus
//!   AD-QL(0) with the reference code's privileged behaviour;
//! - `adrl-acrobot`: A-DQN and AD-DQN on delayed Acrobot, Δ ∈ {5, 10, 25, 50}, deterministic
//!   and stochastic (a random action with probability 0.1);
//! - `adrl-mujoco`: the AD-RL table — A-SAC, DC/AC, DIDA, BPQL, AD-SAC × hopper, walker2d,
//!   halfcheetah × Δ 5/25/50 — normalised as §0.3 says with Ret_df from our delay-free SAC
//!   (cells of this grid; DIDA's expert is the same run) and Ret_rand from uniform-random
//!   rollouts, beside the paper's numbers.

use super::grid::{Cell, CellOutcome, GridOptions};
use super::table::{CurveGroup, ReproTable, Run, Series, Stat, TableCell, TableRow};
use super::walkers::{self, Method, WalkerGrid};
use crate::RlError;
use crate::run::RunConfig;

fn seeds(opts: &GridOptions, full: usize, quick: usize) -> Vec<u64> {
    let n = opts.seeds.unwrap_or(if opts.quick { quick } else { full });
    (1..=n as u64).collect()
}

fn config(algo: &str, env: &str, seed: u64, steps: Option<u64>) -> Result<RunConfig, RlError> {
    let mut c = RunConfig::preset(algo, env)?;
    c.set_seed(seed);
    if let Some(s) = steps {
        c.set_total_steps(s);
    }
    c.resolve()?;
    Ok(c)
}

/// The mean of a run's evaluations from `from` (a fraction of the run) on.
fn mean_from(o: &CellOutcome, from: f64) -> f64 {
    let n = o.evals.len();
    let start = ((n as f64 * from) as usize).min(n.saturating_sub(1));
    let tail = &o.evals[start..];
    tail.iter().map(|e| e.mean).sum::<f64>() / tail.len() as f64
}

/// The outcomes whose labels match every `(key, value)`.
pub(super) fn group<'a>(outs: &'a [CellOutcome], keys: &[(&str, &str)]) -> Vec<&'a CellOutcome> {
    outs.iter()
        .filter(|o| keys.iter().all(|(k, v)| o.label(k) == *v))
        .collect()
}

/// One method's curves: each outcome's evaluations, x scaled by `x_scale`.
pub(super) fn series(label: &str, outs: &[&CellOutcome], x_scale: f64) -> Series {
    Series {
        label: label.into(),
        runs: outs
            .iter()
            .map(|o| Run {
                seed: o.seed(),
                points: o
                    .curve()
                    .into_iter()
                    .map(|(x, y)| (x * x_scale, y))
                    .collect(),
            })
            .collect(),
    }
}

// ---------------------------------------------------------------- adrl-toy

const TOY_METHODS: &[(&str, &str, Option<usize>, bool)] = &[
    ("A-QL", "a-ql", None, false),
    ("AD-QL(0)", "ad-ql", Some(0), false),
    ("AD-QL(5)", "ad-ql", Some(5), false),
    ("AD-QL(0), reference acting", "ad-ql", Some(0), true),
];

/// The `adrl-toy` grid: A-QL, AD-QL(0), AD-QL(5) and AD-QL(0) with the reference code's
/// privileged acting on the toy MDPs at Δ = 10, deterministic (100 episodes) and stochastic
/// (1,000 episodes; 300 with `--quick`); 100 seeds (10 with `--quick`) unless `--seeds`.
pub fn toy_cells(opts: &GridOptions) -> Result<Vec<Cell>, RlError> {
    let mut cells = Vec::new();
    let stochastic_episodes = if opts.quick { 300 } else { 1_000 };
    for (kind, episodes) in [
        ("deterministic", 100u64),
        ("stochastic", stochastic_episodes),
    ] {
        for &(name, algo, tau, privileged) in TOY_METHODS {
            for seed in seeds(opts, 100, 10) {
                let env = format!("adrl-toy:kind={kind},delay=10");
                let mut c = config(algo, &env, seed, Some(episodes))?;
                if let Some(t) = tau {
                    c.set_agent("aux_delay", t as i64);
                }
                c.set_trainer("privileged_acting", privileged);
                c.resolve()?;
                cells.push(Cell::new(
                    c,
                    &[
                        ("a_setting", kind.to_string()),
                        ("b_method", name.to_string()),
                        ("c_seed", format!("s{seed}")),
                    ],
                ));
            }
        }
    }
    Ok(cells)
}

/// The `adrl-toy` table: each method's greedy return averaged over all episodes and over
/// the last 10 % of them, per setting, with its learning curves over episodes.
pub fn toy_table(opts: &GridOptions, outs: &[CellOutcome]) -> Result<ReproTable, RlError> {
    let columns: Vec<String> = TOY_METHODS.iter().map(|m| m.0.to_string()).collect();
    let mut rows = Vec::new();
    let mut curves = Vec::new();
    for kind in ["deterministic", "stochastic"] {
        for (what, from) in [
            ("mean over all episodes", 0.0),
            ("last 10% of episodes", 0.9),
        ] {
            let cells = TOY_METHODS
                .iter()
                .map(|m| {
                    let g = group(outs, &[("a_setting", kind), ("b_method", m.0)]);
                    let pairs: Vec<(u64, f64)> =
                        g.iter().map(|o| (o.seed(), mean_from(o, from))).collect();
                    TableCell {
                        ours: Stat::of(&pairs),
                        ..TableCell::default()
                    }
                })
                .collect();
            rows.push(TableRow {
                label: format!("{kind}, Δ = 10: {what}"),
                cells,
            });
        }
        curves.push(CurveGroup {
            title: format!("toy MDP ({kind}), Δ = 10: greedy Q^Δ return after each episode"),
            x_label: "episode".into(),
            y_label: "mean return of 10 greedy rollouts".into(),
            percentiles: false,
            series: TOY_METHODS
                .iter()
                .map(|m| {
                    series(
                        m.0,
                        &group(outs, &[("a_setting", kind), ("b_method", m.0)]),
                        1.0,
                    )
                })
                .collect(),
        });
    }
    let n = seeds(opts, 100, 10).len();
    Ok(ReproTable {
        grid: "adrl-toy".into(),
        title: "AD-RL tabular study: A-QL vs AD-QL on the toy MDPs (Δ = 10)".into(),
        protocol: vec![
            format!(
                "{}{n} seeds per method; η = 0.2, ε = 0.1, γ = 1; deterministic MDP 100 episodes, stochastic (p = 0.1) {} episodes of 100 steps.",
                if opts.quick { "QUICK (--quick): " } else { "" },
                if opts.quick { "300 (the paper: 1,000)" } else { "1,000" }
            ),
            "After every episode, 10 greedy rollouts of Q^Δ on the delayed env (random start actions); values are the mean greedy return.".into(),
            "Firewall on: the policies act on Q^Δ(x) alone, except the last column, which acts as the reference code does (privileged: the auxiliary table at the fresher x^τ).".into(),
        ],
        row_header: "setting".into(),
        columns,
        rows,
        curves,
        notes: vec![
            "The paper gives these as figures only (titles: deterministic 'AD-QL(0) > AD-QL(5) > A-QL', stochastic 'AD-QL(5) > A-QL > AD-QL(0)'); there are no published numbers to print beside ours.".into(),
            "The reference scripts multiply the bootstrap by d instead of 1 − d and compare a table entry with itself, so their AD-QL update equals A-QL's and only the (privileged) behaviour differs (algorithms.md §20 row 15); we run the corrected updates.".into(),
        ],
    })
}

// ---------------------------------------------------------------- adrl-acrobot

const ACROBOT_METHODS: &[(&str, &str)] = &[("A-DQN", "a-dqn"), ("AD-DQN", "ad-dqn")];

fn acrobot_delays(opts: &GridOptions) -> Vec<usize> {
    if opts.quick {
        vec![10, 25]
    } else {
        vec![5, 10, 25, 50]
    }
}

fn acrobot_settings(opts: &GridOptions) -> Vec<&'static str> {
    if opts.quick {
        vec!["deterministic"]
    } else {
        vec!["deterministic", "stochastic"]
    }
}

/// The `adrl-acrobot` grid: A-DQN and AD-DQN on Acrobot, Δ ∈ {5, 10, 25, 50}, deterministic
/// and stochastic (random action with probability 0.1); 5 seeds unless `--seeds`. `--quick`:
/// 2 seeds, Δ 10 and 25, deterministic only, 100,000 steps.
pub fn acrobot_cells(opts: &GridOptions) -> Result<Vec<Cell>, RlError> {
    let steps = if opts.quick { Some(100_000) } else { None };
    let mut cells = Vec::new();
    for setting in acrobot_settings(opts) {
        for d in acrobot_delays(opts) {
            for &(name, algo) in ACROBOT_METHODS {
                for seed in seeds(opts, 5, 2) {
                    let noise = if setting == "stochastic" {
                        ",random_action=0.1"
                    } else {
                        ""
                    };
                    let env = format!("acrobot:delay={d}{noise}");
                    let c = config(algo, &env, seed, steps)?;
                    cells.push(Cell::new(
                        c,
                        &[
                            ("a_setting", setting.to_string()),
                            ("b_delay", format!("d{d}")),
                            ("c_method", name.to_string()),
                            ("d_seed", format!("s{seed}")),
                        ],
                    ));
                }
            }
        }
    }
    Ok(cells)
}

/// The `adrl-acrobot` table: final evaluation returns per setting and delay, with the
/// learning curves.
pub fn acrobot_table(opts: &GridOptions, outs: &[CellOutcome]) -> Result<ReproTable, RlError> {
    let mut rows = Vec::new();
    let mut curves = Vec::new();
    for setting in acrobot_settings(opts) {
        for d in acrobot_delays(opts) {
            let dl = format!("d{d}");
            let cells = ACROBOT_METHODS
                .iter()
                .map(|m| {
                    let g = group(
                        outs,
                        &[("a_setting", setting), ("b_delay", &dl), ("c_method", m.0)],
                    );
                    let pairs: Vec<(u64, f64)> = g
                        .iter()
                        .map(|o| (o.seed(), o.summary.final_eval_mean))
                        .collect();
                    TableCell {
                        ours: Stat::of(&pairs),
                        ..TableCell::default()
                    }
                })
                .collect();
            rows.push(TableRow {
                label: format!("Acrobot-v1, Δ = {d}, {setting}"),
                cells,
            });
            curves.push(CurveGroup {
                title: format!("Acrobot, Δ = {d}, {setting}"),
                x_label: "environment steps".into(),
                y_label: "evaluation return".into(),
                percentiles: false,
                series: ACROBOT_METHODS
                    .iter()
                    .map(|m| {
                        series(
                            m.0,
                            &group(
                                outs,
                                &[("a_setting", setting), ("b_delay", &dl), ("c_method", m.0)],
                            ),
                            1.0,
                        )
                    })
                    .collect(),
            });
        }
    }
    let n = seeds(opts, 5, 2).len();
    let budget = if opts.quick { "100k" } else { "500k" };
    Ok(ReproTable {
        grid: "adrl-acrobot".into(),
        title: "AD-RL on delayed Acrobot: A-DQN vs AD-DQN (Δτ = 0)".into(),
        protocol: vec![
            format!(
                "{}{n} seeds, {budget} environment steps each, AD-DQN's settings for both methods (rl/presets/a-dqn, ad-dqn); final evaluation: 10 greedy episodes on the delayed env, mean ± std over seeds. A random policy scores −500.",
                if opts.quick { "QUICK (--quick, Δ ∈ {10, 25}, deterministic only): " } else { "" }
            ),
            "Stochastic: the env executes a uniform random action with probability 0.1 (training and evaluation); the agent records its own.".into(),
        ],
        row_header: "task".into(),
        columns: ACROBOT_METHODS.iter().map(|m| m.0.to_string()).collect(),
        rows,
        curves,
        notes: vec![
            "The paper shows Acrobot as figures only (no numbers in the seed); a CleanRL-style reference reached −85 and −159 with AD-DQN at Δ = 25 on two seeds at 500k steps, while A-DQN stayed at −500 (the issue's record).".into(),
        ],
    })
}

// ---------------------------------------------------------------- adrl-mujoco

/// The AD-RL table's methods: ours, and the paper's column.
pub(super) const MUJOCO_METHODS: &[Method] = &[
    Method {
        name: "A-SAC",
        algo: Some("a-sac"),
        paper: "A-SAC",
    },
    Method {
        name: "DC/AC",
        algo: Some("dcac"),
        paper: "DC/AC",
    },
    Method {
        name: "DIDA",
        algo: Some("dida"),
        paper: "DIDA",
    },
    Method {
        name: "BPQL",
        algo: Some("bpql"),
        paper: "BPQL",
    },
    Method {
        name: "AD-SAC",
        algo: Some("ad-sac"),
        paper: "AD-SAC (ours)",
    },
];

static MUJOCO: WalkerGrid = WalkerGrid {
    name: "adrl-mujoco",
    title: "AD-RL table: normalised return on delayed MuJoCo-v4 tasks, Δ = 5, 25, 50",
    methods: MUJOCO_METHODS,
    delays: &[5, 25, 50],
    quick_delays: &[5],
    stochastic: false,
    version: "-v4",
    paper: include_str!("../../data/paper-tables/adrl_mujoco_v4_normalized_delays_5_25_50.json"),
    paper_note: "Paper figures: the AD-RL table of the slides 'Reinforcement Learning in Time-delay System' (rl/data/paper-tables/adrl_mujoco_v4_normalized_delays_5_25_50.json); the slides do not define the normalisation, seeds or budget (the VDPO slide's copy says 1M steps).",
    beliefs: None,
};

/// The `adrl-mujoco` grid: A-SAC, DC/AC, DIDA, BPQL, AD-SAC × hopper, walker2d, halfcheetah ×
/// Δ 5/25/50, plus the delay-free SAC runs (Ret_df, and DIDA's expert).
pub fn mujoco_cells(opts: &GridOptions) -> Result<Vec<Cell>, RlError> {
    walkers::cells(&MUJOCO, opts)
}

/// The `adrl-mujoco` table: scores normalised by Ret_df and Ret_rand (algorithms.md §0.3)
/// beside the AD-RL paper's.
pub fn mujoco_table(opts: &GridOptions, outs: &[CellOutcome]) -> Result<ReproTable, RlError> {
    walkers::table(&MUJOCO, opts, outs)
}
