//! `delayed-pendulum`, the default job (`delayrl` with no arguments): the field's first result
//! in about two minutes. SAC without delay sets the ceiling; at Δ = 10 observation delay the
//! augmented-state baseline A-SAC loses most of it (its input grows to |S| + Δ|A| and its
//! critic must learn what the delay hides); BPQL, whose critic learns on the true states the
//! replay supplies in hindsight, and AD-SAC, whose actor improves against a short-delay
//! critic, recover it.

use super::grid::{Cell, CellOutcome, GridOptions};
use super::table::{CurveGroup, ReproTable, Run, Series, Stat, TableCell, TableRow};
use crate::RlError;
use crate::run::RunConfig;

const ARMS: &[(&str, &str, usize)] = &[
    ("SAC, no delay", "sac", 0),
    ("A-SAC, Δ = 10", "a-sac", 10),
    ("BPQL, Δ = 10", "bpql", 10),
    ("AD-SAC, Δ = 10", "ad-sac", 10),
];

fn seeds(opts: &GridOptions) -> Vec<u64> {
    (1..=opts.seeds.unwrap_or(1) as u64).collect()
}

/// The `delayed-pendulum` grid: delay-free SAC and A-SAC, BPQL, AD-SAC at Δ = 10 on
/// Pendulum, 30,000 steps (15,000 with `--quick`), one seed unless `--seeds`.
pub fn cells(opts: &GridOptions) -> Result<Vec<Cell>, RlError> {
    let mut cells = Vec::new();
    for &(name, algo, delay) in ARMS {
        for seed in seeds(opts) {
            let env = if delay == 0 {
                "pendulum".to_string()
            } else {
                format!("pendulum:delay={delay}")
            };
            let mut c = RunConfig::preset(algo, &env)?;
            c.set_seed(seed);
            c.set_total_steps(if opts.quick { 15_000 } else { 30_000 });
            c.resolve()?;
            cells.push(Cell::new(
                c,
                &[
                    ("a_method", name.to_string()),
                    ("b_seed", format!("s{seed}")),
                ],
            ));
        }
    }
    Ok(cells)
}

/// The `delayed-pendulum` table: each arm's final and best evaluation, with the learning
/// curves.
pub fn table(opts: &GridOptions, outs: &[CellOutcome]) -> Result<ReproTable, RlError> {
    let of = |name: &str| -> Vec<&CellOutcome> {
        outs.iter()
            .filter(|o| o.label("a_method") == name)
            .collect()
    };
    let row = |what: &str, f: &dyn Fn(&CellOutcome) -> f64| TableRow {
        label: what.into(),
        cells: ARMS
            .iter()
            .map(|a| TableCell {
                ours: Stat::of(&of(a.0).iter().map(|o| (o.seed(), f(o))).collect::<Vec<_>>()),
                ..TableCell::default()
            })
            .collect(),
    };
    let steps = if opts.quick { "15k" } else { "30k" };
    Ok(ReproTable {
        grid: "delayed-pendulum".into(),
        title: "Delayed Pendulum: what a 10-step observation delay does, and what the delayed-RL methods recover".into(),
        protocol: vec![
            format!(
                "{}{} seed(s), {steps} environment steps each, the algorithms' Pendulum presets (rl/presets/*/pendulum.toml); evaluation: 10 deterministic episodes on the (delayed) env every 2k steps. A random policy scores about -1,230, a good one about -150.",
                if opts.quick { "QUICK: " } else { "" },
                seeds(opts).len()
            ),
            "Firewall on: every delayed policy acts on what the delayed agent sees, x_t = (s_{t-10}, a_{t-10}, …, a_{t-1}); BPQL's and AD-SAC's critics learn from true states released 11 steps later.".into(),
        ],
        row_header: "return".into(),
        columns: ARMS.iter().map(|a| a.0.to_string()).collect(),
        rows: vec![
            row("final evaluation", &|o| o.summary.final_eval_mean),
            row("best evaluation", &|o| o.summary.best_eval_mean),
        ],
        curves: vec![CurveGroup {
            title: "Pendulum-v1: delay-free SAC vs the delayed methods at Δ = 10".into(),
            x_label: "environment steps".into(),
            y_label: "evaluation return".into(),
            percentiles: false,
            series: ARMS
                .iter()
                .map(|a| Series {
                    label: a.0.into(),
                    runs: of(a.0)
                        .iter()
                        .map(|o| Run {
                            seed: o.seed(),
                            points: o.curve(),
                        })
                        .collect(),
                })
                .collect(),
        }],
        notes: vec![
            "More: `delayrl reproduce adrl-mujoco` (the AD-RL table), `adrl-acrobot`, `adrl-toy`; `delayrl list` for every algorithm and env.".into(),
        ],
    })
}
