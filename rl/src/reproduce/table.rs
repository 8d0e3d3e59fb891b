//! What a reproduction reports: a table of our per-seed numbers beside the paper's, and the
//! learning curves of its cells, written as `table.md`, `table.json` and (report.rs)
//! `report.html`. Nothing here holds wall-clock times, so a sharded and merged run writes
//! the same bytes as a single-process one.

use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

/// Mean ± std (population) over seeds, with every seed's value.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Stat {
    /// The mean over seeds.
    pub mean: f64,
    /// The population standard deviation over seeds (divided by n).
    pub std: f64,
    /// Every seed's value, in the order given.
    pub values: Vec<f64>,
    /// The seeds, parallel to `values`.
    pub seeds: Vec<u64>,
}

impl Stat {
    /// The statistics of (seed, value) pairs; None for no pairs.
    pub fn of(pairs: &[(u64, f64)]) -> Option<Stat> {
        if pairs.is_empty() {
            return None;
        }
        let n = pairs.len() as f64;
        let mean = pairs.iter().map(|p| p.1).sum::<f64>() / n;
        let std = (pairs.iter().map(|p| (p.1 - mean).powi(2)).sum::<f64>() / n).sqrt();
        Some(Stat {
            mean,
            std,
            values: pairs.iter().map(|p| p.1).collect(),
            seeds: pairs.iter().map(|p| p.0).collect(),
        })
    }
}

/// The p-quantile (0 ≤ p ≤ 1) of ascending `sorted` values, interpolated linearly between
/// order statistics (numpy's default); NaN when empty.
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let at = p * (sorted.len() - 1) as f64;
    let (k, frac) = (at.floor() as usize, at.fract());
    let next = sorted[(k + 1).min(sorted.len() - 1)];
    sorted[k] + frac * (next - sorted[k])
}

/// A published mean ± std (std may be absent).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Published {
    /// The published mean.
    pub mean: f64,
    /// The published standard deviation, if the paper gives one.
    pub std: Option<f64>,
}

/// One cell of the table: ours over seeds, the paper's, or why there is no number.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TableCell {
    /// Our number over seeds (None: not run, or no seed finished).
    pub ours: Option<Stat>,
    /// The paper's number, shown in parentheses.
    pub paper: Option<Published>,
    /// Shown instead of a number when `ours` is absent ("not reproduced: no environment"),
    /// beside it in brackets otherwise ("2 of 5 seeds").
    pub note: Option<String>,
}

/// One row of the table: its label (the first column) and one cell per value column.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TableRow {
    /// The row's label, e.g. the method or the task.
    pub label: String,
    /// One cell per entry of `ReproTable::columns`.
    pub cells: Vec<TableCell>,
}

/// A learning curve of one cell: (x, evaluation mean) points.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Run {
    /// The run's training seed.
    pub seed: u64,
    /// (x, evaluation mean) points in x order; x is the group's `x_label` (environment steps,
    /// episodes, ...).
    pub points: Vec<(f64, f64)>,
}

/// One method's runs in a curve group.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Series {
    /// The method's name in the legend.
    pub label: String,
    /// One run per seed.
    pub runs: Vec<Run>,
}

/// Curves drawn in one plot (the same task and setting, every method overlaid).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CurveGroup {
    /// The plot's title (task and setting).
    pub title: String,
    /// The x axis's label (e.g. `environment steps`).
    pub x_label: String,
    /// The y axis's label (e.g. `evaluation return`).
    pub y_label: String,
    /// One series per method.
    pub series: Vec<Series>,
    /// Draw each series as its median with 10–90 % and 25–75 % bands over seeds (for studies
    /// over many seeds, the ARS paper's figure) instead of mean ± std with every seed faint.
    #[serde(default)]
    pub percentiles: bool,
}

/// A reproduction's result.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReproTable {
    /// The reproduction's name (`delayrl reproduce NAME`).
    pub grid: String,
    /// The table's title (the paper and its table).
    pub title: String,
    /// What was run and how it is measured (budget, seeds, normalisation, `--quick`).
    pub protocol: Vec<String>,
    /// The table's first column heading and its value columns.
    pub row_header: String,
    /// The value columns' headings.
    pub columns: Vec<String>,
    /// The table's rows.
    pub rows: Vec<TableRow>,
    /// The learning-curve plots, one per task and setting (`curves-K.svg`, report.html).
    pub curves: Vec<CurveGroup>,
    /// Where the published numbers come from, deviations, caveats.
    pub notes: Vec<String>,
}

fn fmt_num(v: f64) -> String {
    if v.abs() >= 100.0 {
        format!("{v:.0}")
    } else if v.abs() >= 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

impl TableCell {
    /// "ours (paper)" as the markdown table shows it.
    pub fn text(&self) -> String {
        let ours = match (&self.ours, &self.note) {
            // one seed has no spread to show
            (Some(s), n) => {
                let stat = if s.values.len() == 1 {
                    fmt_num(s.mean)
                } else {
                    format!("{} ± {}", fmt_num(s.mean), fmt_num(s.std))
                };
                // a remark on our number ("2 of 5 seeds")
                match n {
                    Some(n) => format!("{stat} [{n}]"),
                    None => stat,
                }
            }
            (None, Some(n)) => n.clone(),
            (None, None) => "—".into(),
        };
        match &self.paper {
            Some(p) => match p.std {
                Some(sd) => format!("{ours} ({} ± {})", fmt_num(p.mean), fmt_num(sd)),
                None => format!("{ours} ({})", fmt_num(p.mean)),
            },
            None => ours,
        }
    }
}

impl ReproTable {
    /// The markdown the command prints and writes as `table.md`.
    pub fn markdown(&self) -> String {
        let mut out = format!("# {}\n\n", self.title);
        for p in &self.protocol {
            writeln!(out, "- {p}").unwrap();
        }
        out.push('\n');
        writeln!(
            out,
            "| {} | {} |",
            self.row_header,
            self.columns.join(" | ")
        )
        .unwrap();
        writeln!(out, "|---|{}", "---|".repeat(self.columns.len())).unwrap();
        for r in &self.rows {
            let cells: Vec<String> = r.cells.iter().map(|c| c.text()).collect();
            writeln!(out, "| {} | {} |", r.label, cells.join(" | ")).unwrap();
        }
        if !self.notes.is_empty() {
            out.push('\n');
            for n in &self.notes {
                writeln!(out, "{n}").unwrap();
            }
        }
        out
    }
    /// The table as pretty-printed JSON (`table.json`): every cell's per-seed numbers.
    pub fn json(&self) -> String {
        serde_json::to_string_pretty(self).expect("tables serialise")
    }
}
