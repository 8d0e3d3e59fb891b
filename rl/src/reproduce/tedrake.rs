//! `tedrake-return-map`: Tedrake, Zhang & Seung (2004)'s return-map table on delayrl's
//! compass-gait walker (algorithms.md §17, walkers.md §12.4). The paper fits
//! x̂(n+1) − x̂* = A (x̂(n) − x̂*) to many trials of its 3D Toddler and lists A's eigenvalues for
//! the passive walker, two hand-designed controllers and the learned feedback; the claim we
//! reproduce on our 2D walker is the qualitative one: learning (`tedrake-ac`, from W = 0, the
//! passive gait) shrinks the largest eigenvalue modulus, and the learned walker survives slope
//! noise that makes the passive walker fall.
//!
//! Each cell is a `tedrake-ac` run on `compass-gait-map` with a per-step slope of 3° ± 0.5°
//! (the passive walker falls after about 23 footsteps there; at the env's default ± 1° no
//! torque held for a step keeps it up for long, so neither learns much). The table then, for
//! the passive walker and for each seed's learned policy: finds the closed-loop map's fixed
//! point on the nominal 3° slope, fits A by least squares to one-step transitions from 200
//! perturbed starts (`return_map::analyse`), and counts footsteps before a fall over 100
//! noisy episodes shared by every controller.

use envs::compass_gait::{CompassGaitParams, from_section, passive_gait, section, walking_step};
use envs::{Action, AgentView, EnvSpec};

use super::grid::{Cell, CellOutcome, GridOptions};
use super::table::{CurveGroup, Published, ReproTable, Run, Series, Stat, TableCell, TableRow};
use crate::RlError;
use crate::learner::Policy;
use crate::return_map::{ReturnMapFit, analyse};
use crate::run::RunConfig;

/// The training env: the return map with each footstep's slope 3° + U(±0.5°).
pub const ENV: &str = "compass-gait-map:slope_noise_deg=0.5";
/// The nominal slope of the analysis (the env's default).
const SLOPE_DEG: f64 = 3.0;
/// Half-widths of the perturbations A is fitted from, on (θ_st, ω_st, ω_sw): a hundredth of the
/// env's reset noise: deep in the linear regime, so A is the map's Jacobian.
const PERTURBATION: [f64; 3] = [2e-4, 1e-3, 1e-3];
/// Perturbed starts per fit.
const TRIALS: usize = 200;
/// Noisy episodes in which footsteps before a fall are counted (seeds 1_000_000 + i).
const SURVIVAL_EPISODES: u64 = 100;

fn seeds(opts: &GridOptions) -> Vec<u64> {
    (1..=opts.seeds.unwrap_or(if opts.quick { 2 } else { 5 }) as u64).collect()
}

fn footsteps(opts: &GridOptions) -> u64 {
    if opts.quick { 20_000 } else { 60_000 }
}

/// One `tedrake-ac` run per seed: 60,000 footsteps (20,000 with `--quick`), 5 seeds (2).
pub fn cells(opts: &GridOptions) -> Result<Vec<Cell>, RlError> {
    seeds(opts)
        .into_iter()
        .map(|seed| {
            let mut c = RunConfig::preset("tedrake-ac", ENV)?;
            c.set_seed(seed);
            c.set_total_steps(footsteps(opts));
            c.resolve()?;
            Ok(Cell::new(
                c,
                &[
                    ("a_method", "Learned feedback".to_string()),
                    ("b_seed", format!("s{seed}")),
                ],
            ))
        })
        .collect()
}

/// The compass gait's closed-loop return map on the nominal slope with `policy` choosing the
/// step's hip torque from the section state (the policy sees the state as the env's f32
/// observation would carry it).
fn closed_loop(policy: &mut dyn Policy) -> impl FnMut(&[f64]) -> Option<Vec<f64>> + '_ {
    let params = CompassGaitParams::default();
    let slope = SLOPE_DEG.to_radians();
    move |x: &[f64]| {
        let obs: Vec<f32> = x.iter().map(|&v| v as f32).collect();
        let u = policy.predict(&AgentView::of_state(&obs)).to_f64()[0];
        let s = walking_step(&params, slope, &from_section(&[x[0], x[1], x[2]], slope), u).ok()?;
        Some(section(&s.post_impact).to_vec())
    }
}

/// Tedrake's fit for `policy` on the compass gait (nominal 3° slope, 200 starts seeded by
/// `seed`), from the passive gait's section as the guess.
pub fn fit_compass_gait(policy: &mut dyn Policy, seed: u64) -> Result<ReturnMapFit, RlError> {
    let passive = passive_gait(&CompassGaitParams::default(), SLOPE_DEG.to_radians())
        .map_err(RlError::config)?;
    let guess = section(&passive.step.post_impact);
    let map = std::cell::RefCell::new(closed_loop(policy));
    // the policy sees f32 observations: the closed loop is exact only to ~1e-7
    analyse(
        &|x| (map.borrow_mut())(x),
        &guess,
        &PERTURBATION,
        TRIALS,
        seed,
        1e-6,
    )
}

/// A slice of the return map through the fixed point: ω_st(n+1) − ω_st* against
/// ω_st(n) − ω_st* for starts x̂* + (0, d, 0), d ∈ [−0.1, 0.1] (the env's reset range).
fn omega_slice(policy: &mut dyn Policy, fit: &ReturnMapFit) -> Vec<(f64, f64)> {
    let mut map = closed_loop(policy);
    let x_star = &fit.fixed_point;
    (-10..=10)
        .filter_map(|k| {
            let d = 0.01 * f64::from(k);
            let next = map(&[x_star[0], x_star[1] + d, x_star[2]])?;
            Some((d, next[1] - x_star[1]))
        })
        .collect()
}

/// Mean footsteps before a fall (or the 100-step limit) of `policy` over the shared noisy
/// episodes.
pub fn footsteps_before_a_fall(policy: &mut dyn Policy) -> Result<f64, RlError> {
    let spec = EnvSpec::parse(ENV).map_err(RlError::from)?;
    let mut env = spec.build_agent_env()?;
    let mut total = 0u64;
    for i in 0..SURVIVAL_EPISODES {
        let mut view = env.reset(Some(1_000_000 + i));
        loop {
            let a = policy.predict(&view);
            let (next, _, terminated, truncated) = env.step(&a)?;
            total += 1;
            view = next;
            if terminated || truncated {
                break;
            }
        }
    }
    Ok(total as f64 / SURVIVAL_EPISODES as f64)
}

/// The passive walker as a policy: zero hip torque.
pub struct PassiveWalker;

impl Policy for PassiveWalker {
    fn act(
        &mut self,
        _: &AgentView,
        _: crate::learner::Mode,
        _: crate::learner::Clock,
        _: &mut rand::rngs::Xoshiro256PlusPlus,
    ) -> Action {
        Action::F64(vec![0.0])
    }
}

fn eigen_text(fit: &ReturnMapFit) -> String {
    fit.eigenvalues
        .iter()
        .map(|&(re, im)| {
            if im.abs() < 5e-3 {
                format!("{re:.2}")
            } else {
                format!("{re:.2}{:+.2}i", im)
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// The paper's row `controller` (tedrake2004_return_map_eigenvalues.json).
fn paper(controller: &str) -> Result<(f64, String, u64), RlError> {
    let json: serde_json::Value = serde_json::from_str(include_str!(
        "../../data/paper-tables/tedrake2004_return_map_eigenvalues.json"
    ))
    .map_err(|e| RlError::config(format!("tedrake2004 table: {e}")))?;
    let row = json["rows"]
        .as_array()
        .and_then(|rows| {
            rows.iter()
                .find(|r| r["labels"]["controller"] == controller)
        })
        .ok_or_else(|| RlError::config(format!("tedrake2004 table: no row {controller}")))?;
    Ok((
        row["values"]["largest_modulus"]
            .as_f64()
            .unwrap_or(f64::NAN),
        row["raw"].as_str().unwrap_or("").to_string(),
        row["labels"]["trials"].as_u64().unwrap_or(0),
    ))
}

/// The table: the paper's four controllers, ours for the passive and the learned ones.
pub fn table(opts: &GridOptions, outs: &[CellOutcome]) -> Result<ReproTable, RlError> {
    let passive_fit = fit_compass_gait(&mut PassiveWalker, 0)?;
    let passive_survival = footsteps_before_a_fall(&mut PassiveWalker)?;
    let passive_slice = omega_slice(&mut PassiveWalker, &passive_fit);
    let (mut learned, mut slices) = (Vec::new(), Vec::new());
    for o in outs {
        let (_, mut agent) = crate::render::load_agent(&o.dir)?;
        let policy = agent.policy();
        let fit = fit_compass_gait(policy, o.seed())?;
        slices.push(Run {
            seed: o.seed(),
            points: omega_slice(policy, &fit),
        });
        learned.push((o.seed(), fit, footsteps_before_a_fall(policy)?));
    }
    let published = |controller: &str| -> Result<TableCell, RlError> {
        let (modulus, _, _) = paper(controller)?;
        Ok(TableCell {
            paper: Some(Published {
                mean: modulus,
                std: None,
            }),
            ..TableCell::default()
        })
    };
    let constant = |v: f64| Stat::of(&[(0, v)]);
    let not_ours = |controller: &str| -> Result<TableRow, RlError> {
        let mut cell = published(controller)?;
        cell.note = Some("not reproduced: the Toddler's hand-designed controllers ([11] of the paper) are not specified".into());
        Ok(TableRow {
            label: controller.into(),
            cells: vec![cell, TableCell::default()],
        })
    };
    let mut passive_cell = published("Passive walking")?;
    passive_cell.ours = constant(passive_fit.largest_modulus);
    let mut learned_cell = published("Learned feedback")?;
    learned_cell.ours = Stat::of(
        &learned
            .iter()
            .map(|(s, f, _)| (*s, f.largest_modulus))
            .collect::<Vec<_>>(),
    );
    let rows = vec![
        TableRow {
            label: "Passive walking (W = 0)".into(),
            cells: vec![
                passive_cell,
                TableCell {
                    ours: constant(passive_survival),
                    ..TableCell::default()
                },
            ],
        },
        not_ours("Hand-designed feed-forward")?,
        not_ours("Hand-designed feedback")?,
        TableRow {
            label: "Learned feedback (tedrake-ac)".into(),
            cells: vec![
                learned_cell,
                TableCell {
                    ours: Stat::of(&learned.iter().map(|(s, _, v)| (*s, *v)).collect::<Vec<_>>()),
                    ..TableCell::default()
                },
            ],
        },
    ];
    let mut notes = vec![format!(
        "Eigenvalues of A, passive walker (ours, {} starts): {}; the paper's Toddler: {}. Newton on the exact map gives 0.580 at 3° (walkers.md §12.2): the fit reproduces it.",
        passive_fit.trials,
        eigen_text(&passive_fit),
        paper("Passive walking")?.1
    )];
    for (seed, f, _) in &learned {
        notes.push(format!(
            "Eigenvalues of A, learned, seed {seed}: {} (fixed point θ_st {:.4}, ω_st {:.4}, ω_sw {:.4}).",
            eigen_text(f),
            f.fixed_point[0],
            f.fixed_point[1],
            f.fixed_point[2]
        ));
    }
    notes.push("The gait: `delayrl render --checkpoint OUT/cells/Learned-feedback_s1 --animate --out gait.svg` (one frame per footstep; `--env compass-gait-map:slope_noise_deg=0.5 --policy zero` for the passive walker's fall).".into());
    notes.push(format!(
        "The paper's learned feedback: {} (its text adds that linearising the learned return map suggests a single eigenvalue of 0.5).",
        paper("Learned feedback")?.1
    ));
    Ok(ReproTable {
        grid: "tedrake-return-map".into(),
        title: "Tedrake, Zhang & Seung 2004: return-map eigenvalues before and after learning (our 2D compass gait, not the 3D Toddler)".into(),
        protocol: vec![
            format!(
                "{}{} seed(s) of tedrake-ac (rl/presets/tedrake-ac/default.toml: γ 0.9, η_w 0.05, η_v 0.2, σ 0.1, 3 tiles per dimension), {} footsteps each from W = 0, on {ENV}: one decision per footstep, a hip torque held for the step, each step's slope 3° + U(±0.5°), reward −‖x̂(n+1) − x̂*‖², a fall −10.",
                if opts.quick { "QUICK: " } else { "" },
                outs.len(),
                footsteps(opts)
            ),
            format!(
                "A: least squares on x̂(n+1) − x̂* = A (x̂(n) − x̂*) over {TRIALS} one-step transitions from x̂* + U(±(2e-4, 1e-3, 1e-3)) on the nominal 3° slope, x̂* the closed loop's fixed point (Newton). Survival: mean footsteps before a fall over {SURVIVAL_EPISODES} noisy episodes (seeds 1,000,000 + i, the same for every controller; 100 is the time limit)."
            ),
            "The paper's robot is the 3D Toddler (9-dimensional section, ankle feedback within the step); ours is the 2D compass gait (3-dimensional section, a torque per step), so only the direction of the change is comparable.".into(),
        ],
        row_header: "controller".into(),
        columns: vec![
            "largest |λ| of A".into(),
            "footsteps before a fall (3° ± 0.5°)".into(),
        ],
        rows,
        curves: vec![
            CurveGroup {
            title: "The return map before and after learning: ω_st one footstep later, through the fixed point (the slope at 0 is A's entry; 1 would be no contraction)".into(),
            x_label: "ω_st(n) − ω_st* (rad/s)".into(),
            y_label: "ω_st(n+1) − ω_st* (rad/s)".into(),
            percentiles: false,
            series: vec![
                Series {
                    label: "passive (W = 0)".into(),
                    runs: vec![Run { seed: 0, points: passive_slice }],
                },
                Series {
                    label: "learned (tedrake-ac)".into(),
                    runs: slices,
                },
                Series {
                    label: "identity".into(),
                    runs: vec![Run { seed: 0, points: vec![(-0.1, -0.1), (0.1, 0.1)] }],
                },
            ],
            },
            CurveGroup {
            title: "tedrake-ac on the compass gait's return map (3° ± 0.5°)".into(),
            x_label: "footsteps".into(),
            y_label: "evaluation return (greedy, 50 episodes)".into(),
            percentiles: false,
            series: vec![Series {
                label: "tedrake-ac".into(),
                runs: outs
                    .iter()
                    .map(|o| Run {
                        seed: o.seed(),
                        points: o.curve(),
                    })
                    .collect(),
            }],
        },
        ],
        notes,
    })
}
