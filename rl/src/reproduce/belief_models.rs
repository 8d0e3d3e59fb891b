//! `delayrl reproduce belief-models`: the analogue of Table 3 of the DT-CORL / DFBT slides —
//! each belief model's parameter count and the time of one forecast (one view → the current
//! state, Δ up to 16 steps ahead), measured on this machine.
//!
//! The paper's rows are an ensemble MLP, a transformer and a diffusion model; ours are the
//! beliefs delayrl has: D-SAC's recursive one-step model (an MLP in the autoencoder's latent
//! space, unrolled Δ times) and DFBT's direct transformer, at the paper's size (10 blocks,
//! 4 heads, width 256) and at the smaller size the DFBT grids train. The ensemble MLP (DATS)
//! and the diffusion belief are not implemented; their rows say so.
//!
//! Timing is wall clock, so unlike the grid reproductions this table is not byte-stable: it
//! is one process, single-threaded, every model timed interleaved with the others (model 1,
//! model 2, …, again), with warm-up calls first; mean ± std and the minimum over the calls.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use envs::AgentView;

use super::table::Published;
use super::walkers::paper_rows;
use crate::RlError;
use crate::belief::{Belief, BeliefConfig, BeliefKind, Normaliser};
use crate::run::{OutMode, check_out_dir, prepare_out_dir};

/// Hopper's sizes (|S| = 11, |A| = 3), the table's task.
const STATE_DIM: usize = 11;
const ACTION_DIM: usize = 3;
const DELAYS: [usize; 3] = [4, 8, 16];

struct Model {
    name: &'static str,
    /// The paper's row, if it has one for this kind of model.
    paper_row: Option<&'static str>,
    cfg: Option<BeliefConfig>,
}

fn models(delay: usize) -> Vec<Model> {
    let base = BeliefConfig {
        delay,
        state_dim: STATE_DIM,
        action_dim: ACTION_DIM,
        dropout: 0.0,
        ..BeliefConfig::default()
    };
    let grid = BeliefConfig {
        d_model: 128,
        layers: 3,
        heads: 4,
        d_ff: 256,
        ..base.clone()
    };
    vec![
        Model {
            name: "Recursive MLP (D-SAC's f(z, a), unrolled Δ times)",
            paper_row: None,
            cfg: Some(BeliefConfig {
                kind: BeliefKind::Recursive,
                ..base.clone()
            }),
        },
        Model {
            name: "Transformer, the paper's size (DFBT: 10 blocks, 4 heads, width 256)",
            paper_row: Some("Transformer"),
            cfg: Some(base),
        },
        Model {
            name: "Transformer, the DFBT grids' size (3 blocks, 4 heads, width 128)",
            paper_row: None,
            cfg: Some(grid),
        },
        Model {
            name: "Ensemble MLP (DATS)",
            paper_row: Some("Ensemble MLP"),
            cfg: None,
        },
        Model {
            name: "Diffusion",
            paper_row: Some("Diffusion"),
            cfg: None,
        },
    ]
}

/// The paper's (parameters in M, inference ms) of `row`.
fn paper(row: &str) -> Option<(f64, Published)> {
    let rows = paper_rows(include_str!(
        "../../data/paper-tables/belief_model_params_inference_table3.json"
    ));
    let r = rows
        .iter()
        .find(|r| r.labels.get("model").and_then(|v| v.as_str()) == Some(row))?;
    let params = r.values.get("Total Parameters (M)")?.as_f64()?;
    let ms = r.values.get("Inference (ms)")?;
    Some((
        params,
        Published {
            mean: ms.get("mean")?.as_f64()?,
            std: ms.get("std").and_then(|s| s.as_f64()),
        },
    ))
}

/// A view with Δ actions in flight (the forecast's full horizon).
fn view(delay: usize) -> AgentView {
    let mut v = AgentView::of_state(&[0.1; STATE_DIM]);
    v.actions = (0..delay * ACTION_DIM)
        .map(|i| ((i * 7 % 11) as f32 / 11.0) - 0.5)
        .collect();
    v.mask = vec![true; delay];
    v.delay = delay;
    v
}

/// One measured row.
#[derive(serde::Serialize)]
struct Measured {
    model: String,
    delay: usize,
    parameters: usize,
    inference_ms_mean: f64,
    inference_ms_std: f64,
    inference_ms_min: f64,
    calls: usize,
}

/// Measures every model at Δ 4, 8, 16 (`calls` timed forecasts each) and writes table.md
/// and table.json into `out`; returns the markdown.
pub fn belief_models(out: &Path, quick: bool, mode: OutMode) -> Result<String, RlError> {
    check_out_dir(out, mode, false)?;
    let calls = if quick { 20 } else { 200 };
    let warmup = if quick { 3 } else { 20 };
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let mut measured = Vec::new();
    for delay in DELAYS {
        let ms = models(delay);
        let beliefs: Vec<Option<Belief>> = ms
            .iter()
            .map(|m| {
                m.cfg
                    .clone()
                    .map(|c| Belief::new(c, Normaliser::identity(STATE_DIM), 0))
                    .transpose()
            })
            .collect::<Result<_, _>>()?;
        let v = view(delay);
        let mut times: Vec<Vec<f64>> = vec![Vec::new(); ms.len()];
        // interleaved: every model once per round, so drift in the machine's speed hits all
        for round in 0..warmup + calls {
            for (k, b) in beliefs.iter().enumerate() {
                let Some(b) = b else { continue };
                let t = Instant::now();
                let s = b.current_state(&v);
                let dt = t.elapsed().as_secs_f64() * 1e3;
                std::hint::black_box(s);
                if round >= warmup {
                    times[k].push(dt);
                }
            }
        }
        for ((m, b), t) in ms.iter().zip(&beliefs).zip(&times) {
            let Some(b) = b else { continue };
            let n = t.len() as f64;
            let mean = t.iter().sum::<f64>() / n;
            let std = (t.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
            measured.push(Measured {
                model: m.name.into(),
                delay,
                parameters: nn::Module::num_params(&b.model),
                inference_ms_mean: mean,
                inference_ms_std: std,
                inference_ms_min: t.iter().cloned().fold(f64::INFINITY, f64::min),
                calls: t.len(),
            });
        }
    }

    let mut md = String::from(
        "# Table 3 analogue: belief models' parameters and inference time, up to 16 steps ahead\n\n",
    );
    writeln!(
        md,
        "- {}Measured here on {cpu}, one thread: one forecast = one view (|S| = 11, |A| = 3, hopper's sizes, Δ actions in flight) → ŝ_t, the call an agent makes per env step; {calls} calls per model after {warmup} warm-up calls, the models interleaved; mean ± std (min) in ms. Untrained weights (the cost does not depend on them).",
        if quick { "QUICK (--quick: fewer calls). " } else { "" }
    )
    .unwrap();
    md.push_str("- The paper's hardware is not stated; its numbers are in brackets.\n\n");
    md.push_str("| model | Δ | Total Parameters (M) | Inference (ms) |\n|---|---|---|---|\n");
    for delay in DELAYS {
        for m in models(delay) {
            let published = m.paper_row.and_then(paper);
            let bracket = |ours: String, theirs: Option<String>| match theirs {
                Some(t) if delay == 16 => format!("{ours} ({t})"),
                _ => ours,
            };
            let Some(r) = measured
                .iter()
                .find(|r| r.model == m.name && r.delay == delay)
            else {
                if delay == 16 {
                    let (p, ms) = published.map_or((None, None), |(p, ms)| {
                        (
                            Some(format!("{p}")),
                            Some(format!("{} ± {}", ms.mean, ms.std.unwrap_or(0.0))),
                        )
                    });
                    writeln!(
                        md,
                        "| {} | {delay} | {} | {} |",
                        m.name,
                        bracket("not implemented".into(), p),
                        bracket("not implemented".into(), ms)
                    )
                    .unwrap();
                }
                continue;
            };
            writeln!(
                md,
                "| {} | {delay} | {} | {} |",
                m.name,
                bracket(
                    format!("{:.3}", r.parameters as f64 / 1e6),
                    published.map(|(p, _)| format!("{p}"))
                ),
                bracket(
                    format!(
                        "{:.3} ± {:.3} ({:.3})",
                        r.inference_ms_mean, r.inference_ms_std, r.inference_ms_min
                    ),
                    published.map(|(_, ms)| format!("{} ± {}", ms.mean, ms.std.unwrap_or(0.0)))
                )
            )
            .unwrap();
        }
    }
    md.push_str("\nPaper figures: Table 3 of the slides 'Reinforcement Learning in Time-delay System' (rl/data/paper-tables/belief_model_params_inference_table3.json), \"up to 16 steps\": shown beside our Δ = 16 rows. The recursive model's cost grows with Δ (Δ sequential steps); the transformer's forecast is one pass over Δ tokens. The side-by-side PyTorch measurement of the same transformer: docs/benchmarks.md.\n");

    prepare_out_dir(out, mode)?;
    nn::write_atomic(&out.join("table.md"), md.as_bytes())?;
    let json = serde_json::json!({ "cpu": cpu, "rows": measured });
    nn::write_atomic(
        &out.join("table.json"),
        serde_json::to_string_pretty(&json)
            .expect("serialises")
            .as_bytes(),
    )?;
    Ok(md)
}
