//! `delayrl reproduce NAME`: reruns a published table as a grid of ordinary training runs
//! (grid.rs) and writes, into its folder, `table.md` (what it prints), `table.json` (every
//! cell's per-seed numbers), each cell's run folder under `cells/`, and `report.html` (the
//! table beside the paper's and every cell's learning curves; report.rs).
//!
//! Every reproduction takes `--quick` (minutes, said in the table's header), `--seeds N`,
//! `--out DIR`, `--jobs N`, `--shard i/n`, `--cell ID` and `--list-cells`; `delayrl merge`
//! builds the table from shards' folders.

pub mod adrl;
pub mod ars;
pub mod belief_models;
pub mod demo;
pub mod dtcorl;
pub mod grid;
pub mod ib_thesis;
pub mod morimoto;
pub mod report;
pub mod sunrise;
pub mod table;
pub mod tedrake;
pub mod vdpo_dfbt;
pub mod walkers;

use std::path::{Path, PathBuf};

use crate::RlError;
use crate::run::Progress;
pub use belief_models::belief_models;
pub use grid::{Cell, CellOutcome, GridFile, GridOptions, Shard};
pub use table::ReproTable;

/// A registered reproduction: its grid and its table.
pub struct Reproduction {
    /// The name `delayrl reproduce NAME` takes (e.g. `adrl-acrobot`).
    pub name: &'static str,
    /// One line: the table, its methods and its grid.
    pub summary: &'static str,
    /// The grid's cells for these options (seed count, `--quick`), in a stable order (the
    /// index `--shard` counts).
    pub cells: fn(&GridOptions) -> Result<Vec<Cell>, RlError>,
    /// The table built from the finished cells' outcomes.
    pub table: fn(&GridOptions, &[CellOutcome]) -> Result<ReproTable, RlError>,
    /// The options beyond `--quick` and `--seeds` it takes (`table`, `protocol`); the others
    /// refuse them.
    pub takes: &'static [&'static str],
}

impl Reproduction {
    /// An error naming the first option given that this reproduction does not take.
    pub fn check_options(&self, options: &GridOptions) -> Result<(), RlError> {
        for (key, given) in [
            ("table", options.table.is_some()),
            ("protocol", options.protocol.is_some()),
        ] {
            if given && !self.takes.contains(&key) {
                return Err(RlError::config(format!(
                    "--{key} is not an option of {} (ib-thesis takes it)",
                    self.name
                )));
            }
        }
        Ok(())
    }
}

/// Every grid reproduction (`belief-models` measures wall-clock times: belief_models.rs).
pub static REPRODUCTIONS: &[Reproduction] = &[
    Reproduction {
        name: "delayed-pendulum",
        summary: "the default job: delay-free SAC vs A-SAC, BPQL and AD-SAC at Δ = 10 on Pendulum (about 3 minutes on 2 cores)",
        cells: demo::cells,
        table: demo::table,
        takes: &[],
    },
    Reproduction {
        name: "adrl-toy",
        summary: "AD-RL's tabular study: A-QL vs AD-QL(0/5) on the toy MDPs, Δ = 10, 100 seeds",
        cells: adrl::toy_cells,
        table: adrl::toy_table,
        takes: &[],
    },
    Reproduction {
        name: "adrl-acrobot",
        summary: "A-DQN vs AD-DQN on delayed Acrobot, Δ ∈ {5, 10, 25, 50}, deterministic and stochastic",
        cells: adrl::acrobot_cells,
        table: adrl::acrobot_table,
        takes: &[],
    },
    Reproduction {
        name: "adrl-mujoco",
        summary: "the AD-RL table: A-SAC, DC/AC, DIDA, BPQL, AD-SAC × hopper, walker2d, halfcheetah × Δ 5/25/50, normalised",
        cells: adrl::mujoco_cells,
        table: adrl::mujoco_table,
        takes: &[],
    },
    Reproduction {
        name: "vdpo-mujoco",
        summary: "the VDPO table: the AD-RL methods and VDPO × hopper, walker2d, halfcheetah × Δ 5/25/50, normalised",
        cells: vdpo_dfbt::vdpo_mujoco_cells,
        table: vdpo_dfbt::vdpo_mujoco_table,
        takes: &[],
    },
    Reproduction {
        name: "vdpo-steps",
        summary: "VDPO's sample efficiency: environment steps until each method's return reaches delay-free SAC's, Δ = 5",
        cells: vdpo_dfbt::vdpo_steps_cells,
        table: vdpo_dfbt::vdpo_steps_table,
        takes: &[],
    },
    Reproduction {
        name: "dfbt-deterministic",
        summary: "the DFBT-SAC table: A-SAC, BPQL, AD-SAC, D-SAC, DFBT-SAC × walkers × constant Δ 8/32/128, with its datasets and beliefs as cells",
        cells: vdpo_dfbt::dfbt_deterministic_cells,
        table: vdpo_dfbt::dfbt_deterministic_table,
        takes: &[],
    },
    Reproduction {
        name: "tedrake-return-map",
        summary: "Tedrake, Zhang & Seung 2004's return-map eigenvalues: tedrake-ac on the compass gait (3° ± 0.5° slopes) from the passive gait, A fitted before and after learning, footsteps before a fall",
        cells: tedrake::cells,
        table: tedrake::table,
        takes: &[],
    },
    Reproduction {
        name: "ars-lqr",
        summary: "ARS V1-t on the LQR against the Riccati optimum: final cost and the samples until within 5 %",
        cells: ars::lqr_cells,
        table: ars::lqr_table,
        takes: &[],
    },
    Reproduction {
        name: "ars-walkers",
        summary: "the ARS Table 2 analogue: maximum average reward of V1, V1-t, V2, V2-t on hopper, walker2d, halfcheetah",
        cells: ars::walkers_cells,
        table: ars::walkers_table,
        takes: &[],
    },
    Reproduction {
        name: "ars-seeds",
        summary: "ARS over 100 seeds (V2-t on the hopper): percentiles of the final evaluation, median curve with percentile bands",
        cells: ars::seeds_cells,
        table: ars::seeds_table,
        takes: &[],
    },
    Reproduction {
        name: "morimoto-biped",
        summary: "Morimoto et al. 2004: morimoto-mbrl on the three-link biped (level, 1°, 4°; with and without ω̂ adaptation) and the five-link biped: trials to walk, eigenvalues of the learned map",
        cells: morimoto::cells,
        table: morimoto::table,
        takes: &[],
    },
    Reproduction {
        name: "sunrise-gym",
        summary: "the SUNRISE Table 1: SAC vs SUNRISE-SAC at 200k steps on hopper, walker2d, halfcheetah, and with noisy rewards r + N(0, 1)",
        cells: sunrise::gym_cells,
        table: sunrise::gym_table,
        takes: &[],
    },
    Reproduction {
        name: "dtcorl-mujoco",
        summary: "the DT-CORL Table 2: IQL, CQL, Belief-IQL, Belief-CQL, DT-CORL × walkers × our medium / medium-expert / medium-replay / expert datasets × Δ 4/8/16 and U(1, k), normalised scores, with the datasets and beliefs as cells",
        cells: dtcorl::mujoco_cells,
        table: dtcorl::mujoco_table,
        takes: &[],
    },
    Reproduction {
        name: "dtcorl-data",
        summary: "the DT-CORL Table 4: DT-CORL, Belief-CQL, Aug-CQL with 25/50/75/100 % of halfcheetah-medium, Δ = 8",
        cells: dtcorl::data_cells,
        table: dtcorl::data_table,
        takes: &[],
    },
    Reproduction {
        name: "ib-thesis",
        summary: "Kumar's Industrial Benchmark thesis, Tables 4.1–4.21 (--table 4.N | all | protocol; default 4.21), DQN/DDQN in the thesis's protocol or ours (--protocol thesis | corrected)",
        cells: ib_thesis::cells,
        table: ib_thesis::table,
        takes: &["table", "protocol"],
    },
    Reproduction {
        name: "dfbt-stochastic",
        summary: "the DFBT-SAC table under stochastic delays Δ ~ U(1, k), k = 8/32/128",
        cells: vdpo_dfbt::dfbt_stochastic_cells,
        table: vdpo_dfbt::dfbt_stochastic_table,
        takes: &[],
    },
];

/// The registered reproduction `name`; an [`RlError::Config`] listing the known names
/// otherwise (`belief-models` included, though it is not a grid).
pub fn reproduction(name: &str) -> Result<&'static Reproduction, RlError> {
    REPRODUCTIONS
        .iter()
        .find(|r| r.name == name)
        .ok_or_else(|| {
            let names: Vec<&str> = REPRODUCTIONS
                .iter()
                .map(|r| r.name)
                .chain(["belief-models"])
                .collect();
            RlError::config(format!(
                "unknown reproduction `{name}` (known: {})",
                names.join(", ")
            ))
        })
}

/// How a grid run is asked for.
#[derive(Clone, Debug)]
pub struct GridRun {
    /// `--quick` and `--seeds`.
    pub options: GridOptions,
    /// The grid's folder (`--out`): grid.json, the tables, and the cells under `cells/`.
    pub out: PathBuf,
    /// Cells run in parallel (`--jobs`; 0 counts as 1).
    pub jobs: usize,
    /// `--shard i/n`: only the cells of this shard.
    pub shard: Option<Shard>,
    /// `--cell ID`: only this cell.
    pub cell: Option<String>,
    /// Only the cells of this phase.
    pub phase: Option<u8>,
    /// `--force`: replace the folder's contents instead of checking that it holds this grid.
    pub force: bool,
    /// How the cells report progress.
    pub progress: Progress,
    /// Every training cell also writes TensorBoard event files (`[log] tensorboard`).
    pub tensorboard: bool,
}

/// What a grid run did: the table if every cell is there, and the wall seconds its cells
/// ran here.
pub struct GridResult {
    /// The table and its files, written only when every cell ran (no shard, cell or phase).
    pub table: Option<ReproTable>,
    /// The wall-clock seconds the selected cells took here.
    pub wall_seconds: f64,
    /// The number of cells the selection took (already finished ones included, though they
    /// were skipped).
    pub cells_run: usize,
}

fn grid_file(r: &Reproduction, options: &GridOptions, cells: &[Cell]) -> GridFile {
    GridFile {
        reproduction: r.name.into(),
        options: options.clone(),
        cells: cells.iter().map(|c| c.id.clone()).collect(),
        delayrl_version: env!("CARGO_PKG_VERSION").into(),
    }
}

/// Runs a reproduction's cells (all, a shard or one) and, when every cell is finished,
/// writes its table.
pub fn run(r: &Reproduction, req: &GridRun) -> Result<GridResult, RlError> {
    r.check_options(&req.options)?;
    let mut cells = (r.cells)(&req.options)?;
    if req.tensorboard {
        for c in &mut cells {
            if let grid::Job::Train(config) = &mut c.job {
                config.log.tensorboard = true;
            }
        }
    }
    let file = grid_file(r, &req.options, &cells);
    grid::check_out(&req.out, &file, req.force)?;
    if let Some(id) = req.cell.as_deref()
        && !cells.iter().any(|c| c.id == id)
    {
        return Err(RlError::config(format!(
            "--cell {id}: no such cell (see --list-cells)"
        )));
    }
    if req.force && req.out.exists() {
        std::fs::remove_dir_all(&req.out).map_err(|e| RlError::io(&req.out, e))?;
    }
    std::fs::create_dir_all(&req.out).map_err(|e| RlError::io(&req.out, e))?;
    nn::write_atomic(
        &req.out.join("grid.json"),
        serde_json::to_string_pretty(&file)
            .expect("serialises")
            .as_bytes(),
    )?;
    let todo = cells
        .iter()
        .enumerate()
        .filter(|(k, c)| {
            req.shard.is_none_or(|s| s.contains(*k))
                && req.cell.as_deref().is_none_or(|id| c.id == id)
                && req.phase.is_none_or(|p| c.phase == p)
        })
        .count();
    let wall = grid::run_cells(
        &cells,
        &req.out,
        grid::Selection {
            shard: req.shard,
            cell: req.cell.as_deref(),
            phase: req.phase,
        },
        req.jobs,
        req.progress,
    )?;
    let complete = req.shard.is_none() && req.cell.is_none() && req.phase.is_none();
    let table = if complete {
        Some(write_table(
            r,
            &req.options,
            &cells,
            std::slice::from_ref(&req.out),
            &req.out,
        )?)
    } else {
        None
    };
    Ok(GridResult {
        table,
        wall_seconds: wall,
        cells_run: todo,
    })
}

/// Reads the cells from `dirs` and writes table.md, table.json and report.html into `out`.
pub fn write_table(
    r: &Reproduction,
    options: &GridOptions,
    cells: &[Cell],
    dirs: &[PathBuf],
    out: &Path,
) -> Result<ReproTable, RlError> {
    let outcomes = grid::collect(cells, dirs)?;
    let table = (r.table)(options, &outcomes)?;
    std::fs::create_dir_all(out).map_err(|e| RlError::io(out, e))?;
    nn::write_atomic(&out.join("table.md"), table.markdown().as_bytes())?;
    nn::write_atomic(&out.join("table.json"), table.json().as_bytes())?;
    let html =
        report::report_html(&table).map_err(|e| RlError::config(format!("report.html: {e}")))?;
    nn::write_atomic(&out.join("report.html"), html.as_bytes())?;
    for (k, g) in table.curves.iter().enumerate() {
        let svg =
            report::curve_group_svg(g).map_err(|e| RlError::config(format!("curves: {e}")))?;
        nn::write_atomic(&out.join(format!("curves-{k}.svg")), svg.as_bytes())?;
    }
    Ok(table)
}

/// `delayrl merge DIR… --out OUT`: the table of the shards in `dirs` (every one holding the
/// same reproduction and options), written into `out`.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<ReproTable, RlError> {
    let mut file: Option<GridFile> = None;
    for d in dirs {
        let path = d.join("grid.json");
        let text = std::fs::read_to_string(&path).map_err(|e| RlError::io(&path, e))?;
        let f: GridFile = serde_json::from_str(&text)
            .map_err(|e| RlError::config(format!("{}: {e}", path.display())))?;
        match &file {
            None => file = Some(f),
            Some(g) if g.reproduction != f.reproduction || g.options != f.options => {
                return Err(RlError::config(format!(
                    "{}: holds {} with {:?}, the first folder {} with {:?}",
                    d.display(),
                    f.reproduction,
                    f.options,
                    g.reproduction,
                    g.options
                )));
            }
            Some(_) => {}
        }
    }
    let file = file.ok_or_else(|| RlError::config("merge needs at least one folder"))?;
    let r = reproduction(&file.reproduction)?;
    let cells = (r.cells)(&file.options)?;
    let table = write_table(r, &file.options, &cells, dirs, out)?;
    nn::write_atomic(
        &out.join("grid.json"),
        serde_json::to_string_pretty(&file)
            .expect("serialises")
            .as_bytes(),
    )?;
    Ok(table)
}

/// `--list-cells`: one JSON line per cell.
pub fn list_cells(r: &Reproduction, options: &GridOptions) -> Result<Vec<String>, RlError> {
    r.check_options(options)?;
    Ok(grid::list_lines(&(r.cells)(options)?))
}
