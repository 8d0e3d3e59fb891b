//! `report.html`: the page a researcher opens first — one self-contained file (inline SVG,
//! no scripts or styles from the network) with the table beside the paper's and every curve
//! group's learning curves overlaid across methods (mean over seeds with a ±1 std band, each
//! seed faintly; or, for studies over many seeds, the median with 10–90 % and 25–75 % bands).
//!
//! A small inline script measures every figure once the page has laid out and writes the
//! count of figures that drew something into `<body data-rendered-figures=…>`; the
//! headless-browser test reads it back (tests/report_browser.rs).

use std::fmt::Write as _;

use plotters::prelude::*;

use super::table::{CurveGroup, ReproTable, percentile};

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Mean and std over runs at each x of the first run (runs of one series share their
/// evaluation steps; a shorter run contributes where it has points).
fn mean_band(runs: &[Vec<(f64, f64)>]) -> Vec<(f64, f64, f64)> {
    let Some(longest) = runs.iter().max_by_key(|r| r.len()) else {
        return Vec::new();
    };
    longest
        .iter()
        .enumerate()
        .map(|(i, &(x, _))| {
            let ys: Vec<f64> = runs.iter().filter_map(|r| r.get(i).map(|p| p.1)).collect();
            let n = ys.len() as f64;
            let m = ys.iter().sum::<f64>() / n;
            let sd = (ys.iter().map(|y| (y - m).powi(2)).sum::<f64>() / n).sqrt();
            (x, m, sd)
        })
        .collect()
}

/// Percentiles over runs on a shared grid of 100 x values (runs of many seeds evaluate at
/// different steps, e.g. ARS's, whose iterations take as many steps as its episodes last):
/// each run's value at x is its latest evaluation at or before x, and the grid spans the x
/// values every run has reached. Returns (x, [p10, p25, p50, p75, p90]).
fn percentile_bands(runs: &[Vec<(f64, f64)>]) -> Vec<(f64, [f64; 5])> {
    let runs: Vec<&Vec<(f64, f64)>> = runs.iter().filter(|r| !r.is_empty()).collect();
    if runs.is_empty() {
        return Vec::new();
    }
    let lo = runs
        .iter()
        .map(|r| r[0].0)
        .fold(f64::NEG_INFINITY, f64::max);
    let hi = runs
        .iter()
        .map(|r| r[r.len() - 1].0)
        .fold(f64::INFINITY, f64::min);
    let n = 100;
    (0..=n)
        .map(|i| {
            let x = if hi > lo {
                lo + (hi - lo) * i as f64 / n as f64
            } else {
                lo
            };
            let mut ys: Vec<f64> = runs
                .iter()
                .map(|r| {
                    r.iter()
                        .take_while(|p| p.0 <= x)
                        .last()
                        .map_or(r[0].1, |p| p.1)
                })
                .collect();
            ys.sort_by(f64::total_cmp);
            let q = |p: f64| percentile(&ys, p);
            (x, [q(0.1), q(0.25), q(0.5), q(0.75), q(0.9)])
        })
        .collect()
}

/// One curve group as an SVG.
pub fn curve_group_svg(group: &CurveGroup) -> Result<String, String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (640, 380)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let pts = group
            .series
            .iter()
            .flat_map(|s| s.runs.iter().flat_map(|r| r.points.iter().copied()));
        let (mut x0, mut x1, mut y0, mut y1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for (x, y) in pts {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        if !x0.is_finite() {
            (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
        }
        if x1 <= x0 {
            x1 = x0 + 1.0;
        }
        let pad = ((y1 - y0) * 0.06).max(1e-6);
        let (y0, y1) = (y0 - pad, y1 + pad);
        // the title and the legend are HTML around the figure (report_html): nothing covers
        // the curves
        let mut chart = ChartBuilder::on(&root)
            .margin(14)
            .x_label_area_size(48)
            .y_label_area_size(72)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc(group.x_label.as_str())
            .y_desc(group.y_label.as_str())
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 16))
            .max_light_lines(0)
            .bold_line_style(BLACK.mix(0.12))
            // steps and episodes print whole; a return map's deviations need decimals
            .x_label_formatter(&|v| {
                if (x1 - x0) >= 10.0 {
                    format!("{v:.0}")
                } else {
                    format!("{v:.2}")
                }
            })
            .y_label_formatter(&|v| {
                if (y1 - y0) >= 10.0 {
                    format!("{v:.0}")
                } else {
                    format!("{v:.2}")
                }
            })
            .draw()
            .map_err(|e| e.to_string())?;
        for (k, s) in group.series.iter().enumerate() {
            let colour = PALETTE[k % PALETTE.len()];
            if group.percentiles {
                // the median, and the 25–75 % and 10–90 % bands (lighter)
                let bands =
                    percentile_bands(&s.runs.iter().map(|r| r.points.clone()).collect::<Vec<_>>());
                for (lo, hi, alpha) in [(0, 4, 0.12), (1, 3, 0.22)] {
                    let upper = bands.iter().map(|b| (b.0, b.1[hi]));
                    let lower = bands.iter().rev().map(|b| (b.0, b.1[lo]));
                    chart
                        .draw_series(std::iter::once(Polygon::new(
                            upper.chain(lower).collect::<Vec<_>>(),
                            colour.mix(alpha),
                        )))
                        .map_err(|e| e.to_string())?;
                }
                chart
                    .draw_series(LineSeries::new(
                        bands.iter().map(|b| (b.0, b.1[2])),
                        colour.stroke_width(2),
                    ))
                    .map_err(|e| e.to_string())?;
                continue;
            }
            for r in &s.runs {
                chart
                    .draw_series(LineSeries::new(r.points.iter().copied(), colour.mix(0.18)))
                    .map_err(|e| e.to_string())?;
            }
            let band = mean_band(&s.runs.iter().map(|r| r.points.clone()).collect::<Vec<_>>());
            let upper: Vec<(f64, f64)> = band.iter().map(|b| (b.0, b.1 + b.2)).collect();
            let lower: Vec<(f64, f64)> = band.iter().rev().map(|b| (b.0, b.1 - b.2)).collect();
            chart
                .draw_series(std::iter::once(Polygon::new(
                    upper.into_iter().chain(lower).collect::<Vec<_>>(),
                    colour.mix(0.15),
                )))
                .map_err(|e| e.to_string())?;
            chart
                .draw_series(LineSeries::new(
                    band.iter().map(|b| (b.0, b.1)),
                    colour.stroke_width(2),
                ))
                .map_err(|e| e.to_string())?;
        }
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(svg)
}

/// The legend of a curve group: one colour key per series, as HTML under its figure.
fn legend_html(group: &CurveGroup) -> String {
    let mut h = String::from("<div class=\"legend\">");
    for (k, s) in group.series.iter().enumerate() {
        let RGBColor(r, g, b) = PALETTE[k % PALETTE.len()];
        let n = s.runs.len();
        write!(
            h,
            "<span class=\"key\"><i style=\"background:#{r:02x}{g:02x}{b:02x}\"></i>{} ({n} seed{})</span>",
            escape(&s.label),
            if n == 1 { "" } else { "s" }
        )
        .unwrap();
    }
    h.push_str("</div>");
    h
}

/// The whole page.
pub fn report_html(t: &ReproTable) -> Result<String, String> {
    let mut h = String::new();
    writeln!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n<title>{}</title>",
        escape(&t.title)
    )
    .unwrap();
    h.push_str(
        "<style>body{font-family:sans-serif;margin:2em;max-width:1400px;color:#222}\
         table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:4px 8px;text-align:right}\
         th:first-child,td:first-child{text-align:left}th{background:#eee}\
         .paper{color:#777;font-size:90%}.note{color:#a33;font-size:90%}\
         .figs{display:flex;flex-wrap:wrap;gap:24px}figure{margin:0;width:640px}\
         figcaption{font-weight:bold;margin:0 0 4px}.legend{font-size:90%;line-height:1.6}\
         .key{display:inline-block;margin-right:14px;white-space:nowrap}\
         .key i{display:inline-block;width:20px;height:3px;vertical-align:middle;margin-right:5px}</style>\n</head>\n",
    );
    writeln!(h, "<body data-grid=\"{}\">", escape(&t.grid)).unwrap();
    writeln!(h, "<h1>{}</h1>\n<ul class=\"protocol\">", escape(&t.title)).unwrap();
    for p in &t.protocol {
        writeln!(h, "<li>{}</li>", escape(p)).unwrap();
    }
    h.push_str("</ul>\n<h2>Table: ours (mean ± std over seeds) beside the paper's</h2>\n");
    writeln!(
        h,
        "<table id=\"results\"><thead><tr><th>{}</th>",
        escape(&t.row_header)
    )
    .unwrap();
    for c in &t.columns {
        write!(h, "<th>{}</th>", escape(c)).unwrap();
    }
    h.push_str("</tr></thead><tbody>\n");
    for r in &t.rows {
        write!(h, "<tr><td>{}</td>", escape(&r.label)).unwrap();
        for c in &r.cells {
            let ours = match (&c.ours, &c.note) {
                (Some(s), _) => format!(
                    "<span title=\"seeds {:?}: {:?}\">{:.3} ± {:.3}</span>",
                    s.seeds, s.values, s.mean, s.std
                ),
                (None, Some(n)) => format!("<span class=\"note\">{}</span>", escape(n)),
                (None, None) => "—".into(),
            };
            let paper = match &c.paper {
                Some(p) => match p.std {
                    Some(sd) => format!(
                        "<br><span class=\"paper\">paper {:.2} ± {:.2}</span>",
                        p.mean, sd
                    ),
                    None => format!("<br><span class=\"paper\">paper {:.2}</span>", p.mean),
                },
                None => String::new(),
            };
            write!(h, "<td>{ours}{paper}</td>").unwrap();
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</tbody></table>\n<h2>Learning curves</h2>\n<div class=\"figs\">\n");
    for (k, g) in t.curves.iter().enumerate() {
        let svg = curve_group_svg(g)?;
        // drop plotters' XML prolog: the SVG sits inside HTML
        let svg = svg.trim_start_matches(|c| c != '<');
        let svg = match svg.find("<svg") {
            Some(i) => &svg[i..],
            None => svg,
        };
        writeln!(
            h,
            "<figure class=\"curve\" id=\"curve-{k}\" data-series=\"{}\"><figcaption>{}</figcaption>{svg}{}</figure>",
            g.series.len(),
            escape(&g.title),
            legend_html(g)
        )
        .unwrap();
    }
    h.push_str("</div>\n");
    if !t.notes.is_empty() {
        h.push_str("<h2>Notes</h2>\n");
        for n in &t.notes {
            writeln!(h, "<p>{}</p>", escape(n)).unwrap();
        }
    }
    h.push_str(
        "<script>\nwindow.addEventListener('load', function () {\n\
         var figs = document.querySelectorAll('figure.curve svg');\n\
         var drawn = 0;\n\
         figs.forEach(function (s) {\n\
           var b = s.getBBox();\n\
           var lines = s.querySelectorAll('polyline, path, polygon').length;\n\
           if (b.width > 100 && b.height > 100 && lines > 0) { drawn += 1; }\n\
         });\n\
         var rows = document.querySelectorAll('#results tbody tr').length;\n\
         document.body.setAttribute('data-rendered-figures', String(drawn));\n\
         document.body.setAttribute('data-figures', String(figs.length));\n\
         document.body.setAttribute('data-table-rows', String(rows));\n\
         });\n</script>\n</body></html>\n",
    );
    Ok(h)
}

#[cfg(test)]
mod tests {
    use super::percentile_bands;

    #[test]
    fn percentile_bands_interpolate_between_order_statistics_on_a_shared_grid() {
        // five runs of constant values 1..5, evaluated at different steps
        let runs: Vec<Vec<(f64, f64)>> = (1..=5)
            .map(|k| vec![(k as f64, k as f64), (100.0 + k as f64, k as f64)])
            .collect();
        let bands = percentile_bands(&runs);
        // the grid spans what every run has reached: from step 5 to step 101
        assert_eq!(bands.first().unwrap().0, 5.0);
        assert_eq!(bands.last().unwrap().0, 101.0);
        for (_, q) in &bands {
            for (got, want) in q.iter().zip([1.4, 2.0, 3.0, 4.0, 4.6]) {
                assert!((got - want).abs() < 1e-12, "{q:?}");
            }
        }
    }
}
