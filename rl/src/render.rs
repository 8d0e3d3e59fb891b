//! `delayrl render`: one episode of a policy (zero, random, or a trained agent loaded from a
//! run folder) drawn as an SVG a person can look at — a strip of frames following the body,
//! with the ground's tick marks showing how far it went, or an animated SVG that plays the
//! episode in real time.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use envs::{EnvSpec, Figure, Part};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;

use crate::RlError;
use crate::learner::{Clock, Learner, Mode};
use crate::run::{RunConfig, saved_config};

/// Who acts during the rendered episode.
pub enum RenderPolicy {
    /// The env's zero (no-op) action every step; an error for envs without one.
    Zero,
    /// Uniform random actions.
    Random,
    /// A trained agent acting deterministically.
    Agent(Box<dyn Learner>),
}

/// How `delayrl render` draws an episode.
#[derive(Clone, Debug)]
pub struct RenderOptions {
    /// Episode reset seed.
    pub seed: u64,
    /// Cut the episode after this many steps.
    pub max_steps: Option<usize>,
    /// Frames in the strip (evenly spaced over the episode).
    pub frames: usize,
    /// An animated SVG of every step instead of a strip.
    pub animate: bool,
}

/// What was drawn.
#[derive(Clone, Debug)]
pub struct Rendered {
    /// The SVG document.
    pub svg: String,
    /// The (undelayed) env's name.
    pub env: String,
    /// Agent steps taken in the episode.
    pub steps: usize,
    /// The undiscounted return of the drawn episode.
    pub episode_return: f64,
    /// Did the episode end in a true termination (not a time limit or `max_steps`)?
    pub terminated: bool,
    /// How far the drawing's centre moved (m).
    pub distance: f64,
    /// Seconds per environment step, when known.
    pub dt: Option<f64>,
}

/// The agent saved in a run folder (`delayrl train --out DIR`) or in its `checkpoint/`
/// folder, with the run's config.
pub fn load_agent(path: &Path) -> Result<(RunConfig, Box<dyn Learner>), RlError> {
    let run_dir: PathBuf = if path.join("config.toml").is_file() {
        path.to_path_buf()
    } else if path.join("agent").is_dir()
        && path
            .parent()
            .is_some_and(|p| p.join("config.toml").is_file())
    {
        path.parent().unwrap().to_path_buf()
    } else {
        return Err(RlError::config(format!(
            "--checkpoint {}: not a run folder (no config.toml) nor its checkpoint/ folder",
            path.display()
        )));
    };
    let cfg = saved_config(&run_dir)?;
    let checkpoint = crate::checkpoint::resolve(&run_dir.join("checkpoint")).ok_or_else(|| {
        RlError::config(format!(
            "--checkpoint {}: the run has no checkpoint/ yet",
            run_dir.display()
        ))
    })?;
    let mut learner = cfg.build()?;
    learner.load_policy(&checkpoint)?;
    Ok((cfg, learner))
}

/// Runs one episode of `policy` on `spec` and draws it.
pub fn render_episode(
    spec: &EnvSpec,
    mut policy: RenderPolicy,
    opts: &RenderOptions,
) -> Result<Rendered, RlError> {
    if opts.frames == 0 {
        return Err(RlError::config("--frames must be at least 1"));
    }
    let mut env = spec.build_delayed()?;
    let name = env.inner().name().to_string();
    let first = env.inner().figure().ok_or_else(|| {
        RlError::config(format!(
            "{name} has no picture to render (walkers and the compass gait do)"
        ))
    })?;
    let space = env.inner().action_space();
    let zero = env.inner().noop_action();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(opts.seed ^ 0x4E4D_E000);
    let mut view = env.reset(Some(opts.seed));
    let mut figures = vec![env.inner().figure().unwrap_or(first)];
    let mut episode_return = 0.0;
    let terminated;
    let clock = Clock {
        step: u64::MAX,
        episode: 0,
    };
    loop {
        let action = match &mut policy {
            RenderPolicy::Zero => zero.clone().ok_or_else(|| {
                RlError::config(format!("{name} has no zero action; use --policy random"))
            })?,
            RenderPolicy::Random => space.sample(&mut rng),
            RenderPolicy::Agent(agent) => agent.policy().act(&view, Mode::Greedy, clock, &mut rng),
        };
        let step = env.step(&action)?;
        episode_return += step.reward;
        figures.push(env.inner().figure().expect("the env drew its first frame"));
        view = step.view;
        if step.terminated || step.truncated || opts.max_steps.is_some_and(|m| figures.len() > m) {
            terminated = step.terminated;
            break;
        }
    }
    let dt = figures[0].seconds_per_step;
    let centre = |f: &Figure| {
        let b = f.bounds();
        0.5 * (b[0] + b[2])
    };
    let distance = centre(figures.last().unwrap()) - centre(&figures[0]);
    let caption = format!(
        "{name} — {} steps, return {episode_return:.1}{}, moved {distance:.2} m",
        figures.len() - 1,
        if terminated { ", terminated" } else { "" }
    );
    let svg = if opts.animate {
        animated_svg(&figures, dt.unwrap_or(0.05), &caption)
    } else {
        strip_svg(&figures, opts.frames, dt, &caption)
    };
    Ok(Rendered {
        svg,
        env: name,
        steps: figures.len() - 1,
        episode_return,
        terminated,
        distance,
        dt,
    })
}

const PANEL_PX: f64 = 180.0;
const PANELS_PER_ROW: usize = 6;

fn colour(part: Part) -> &'static str {
    match part {
        Part::Trunk => "#4a4a4a",
        Part::Right => "#c0392b",
        Part::Left => "#2e6da4",
    }
}

/// A common scale for all frames: metres per panel, from the largest figure.
fn panel_metres(figures: &[Figure]) -> f64 {
    figures
        .iter()
        .map(|f| {
            let b = f.bounds();
            (b[2] - b[0]).max(b[3] - b[1].min(f.ground_height(0.5 * (b[0] + b[2]))))
        })
        .fold(0.0, f64::max)
        * 1.25
}

/// Draws `figure` in a panel whose centre is at world x = `cx` and whose bottom shows the
/// ground; world z up, `scale` pixels per metre, panel origin (ox, oy) in pixels.
fn draw_figure(
    svg: &mut String,
    figure: &Figure,
    cx: f64,
    z_floor: f64,
    scale: f64,
    origin: [f64; 2],
) {
    let px = |p: [f64; 2]| {
        [
            origin[0] + PANEL_PX / 2.0 + (p[0] - cx) * scale,
            origin[1] + PANEL_PX - 20.0 - (p[1] - z_floor) * scale,
        ]
    };
    let half = PANEL_PX / 2.0 / scale;
    // the ground, with a tick every 0.25 m so the motion between frames shows
    let (xa, xb) = (cx - half, cx + half);
    let (ga, gb) = (
        px([xa, figure.ground_height(xa)]),
        px([xb, figure.ground_height(xb)]),
    );
    let _ = writeln!(
        svg,
        r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#8d6e4a" stroke-width="2"/>"##,
        ga[0], ga[1], gb[0], gb[1]
    );
    // ticks counted in quarter metres, so labels are exact whole metres
    let mut quarter = (xa / 0.25).ceil() as i64;
    while (quarter as f64) * 0.25 < xb {
        let tick = quarter as f64 * 0.25;
        quarter += 1;
        let t = px([tick, figure.ground_height(tick)]);
        let major = quarter.rem_euclid(4) == 1;
        let _ = writeln!(
            svg,
            r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#8d6e4a" stroke-width="1"/>"##,
            t[0],
            t[1],
            t[0],
            t[1] + if major { 8.0 } else { 4.0 }
        );
        if major {
            let _ = writeln!(
                svg,
                r##"<text x="{:.1}" y="{:.1}" font-size="9" text-anchor="middle" fill="#8d6e4a">{} m</text>"##,
                t[0],
                t[1] + 17.0,
                (quarter - 1) / 4
            );
        }
    }
    // legs behind, trunk in front
    let mut limbs: Vec<_> = figure.limbs.iter().collect();
    limbs.sort_by_key(|l| match l.part {
        Part::Left => 0,
        Part::Right => 1,
        Part::Trunk => 2,
    });
    for limb in limbs {
        let (a, b) = (px(limb.a), px(limb.b));
        let width = (2.0 * limb.radius * scale).max(1.5);
        let _ = writeln!(
            svg,
            r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{}" stroke-width="{width:.1}" stroke-linecap="round"/>"#,
            a[0],
            a[1],
            b[0],
            b[1],
            colour(limb.part)
        );
    }
}

fn svg_header(width: f64, height: f64) -> String {
    format!(
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width:.0}" height="{height:.0}" viewBox="0 0 {width:.0} {height:.0}" font-family="sans-serif">
<rect width="100%" height="100%" fill="white"/>
"#
    )
}

/// Escapes text for SVG.
fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// `frames` panels evenly spaced over the episode (the first and last included), each
/// following the figure, labelled with its time.
fn strip_svg(figures: &[Figure], frames: usize, dt: Option<f64>, caption: &str) -> String {
    let n = frames.min(figures.len());
    let picks: Vec<usize> = (0..n)
        .map(|i| {
            if n == 1 {
                0
            } else {
                i * (figures.len() - 1) / (n - 1)
            }
        })
        .collect();
    let rows = n.div_ceil(PANELS_PER_ROW);
    let cols = n.min(PANELS_PER_ROW);
    let (width, height) = (cols as f64 * PANEL_PX, rows as f64 * PANEL_PX + 30.0);
    let scale = PANEL_PX / panel_metres(figures);
    let mut svg = svg_header(width, height);
    let _ = writeln!(
        svg,
        r#"<text x="8" y="18" font-size="13">{}</text>"#,
        escape(caption)
    );
    for (k, &i) in picks.iter().enumerate() {
        let origin = [
            (k % PANELS_PER_ROW) as f64 * PANEL_PX,
            30.0 + (k / PANELS_PER_ROW) as f64 * PANEL_PX,
        ];
        let figure = &figures[i];
        let b = figure.bounds();
        let cx = 0.5 * (b[0] + b[2]);
        let z_floor = figure.ground_height(cx);
        let _ = writeln!(
            svg,
            r##"<rect x="{:.1}" y="{:.1}" width="{PANEL_PX}" height="{PANEL_PX}" fill="none" stroke="#ddd"/>"##,
            origin[0], origin[1]
        );
        draw_figure(&mut svg, figure, cx, z_floor, scale, origin);
        let label = match dt {
            Some(dt) => format!("t = {:.2} s (step {i})", i as f64 * dt),
            None => format!("step {i}"),
        };
        let _ = writeln!(
            svg,
            r##"<text x="{:.1}" y="{:.1}" font-size="10" fill="#555">{label}</text>"##,
            origin[0] + 6.0,
            origin[1] + 14.0
        );
    }
    svg.push_str("</svg>\n");
    svg
}

/// Every step as one frame, shown for `dt` seconds in turn, looping (SMIL discrete
/// animation of each frame's `display`: browsers play it when the file is opened).
fn animated_svg(figures: &[Figure], dt: f64, caption: &str) -> String {
    let scale = PANEL_PX / panel_metres(figures);
    let big = 2.0;
    let (width, height) = (big * PANEL_PX, big * PANEL_PX + 30.0);
    let total = dt * figures.len() as f64;
    let mut svg = svg_header(width, height);
    let _ = writeln!(
        svg,
        r#"<text x="8" y="18" font-size="13">{}</text>"#,
        escape(caption)
    );
    for (i, figure) in figures.iter().enumerate() {
        let b = figure.bounds();
        let cx = 0.5 * (b[0] + b[2]);
        // each frame visible during [i·dt, (i+1)·dt) of the loop
        let (start, end) = (
            i as f64 / figures.len() as f64,
            (i + 1) as f64 / figures.len() as f64,
        );
        let values = if i == 0 {
            "inline;none"
        } else {
            "none;inline;none"
        };
        let key_times = if i == 0 {
            format!("0;{end:.6}")
        } else {
            format!("0;{start:.6};{end:.6}")
        };
        let _ = writeln!(
            svg,
            r#"<g display="{}"><animate attributeName="display" values="{values}" keyTimes="{key_times}" dur="{total:.3}s" calcMode="discrete" repeatCount="indefinite"/>"#,
            if i == 0 { "inline" } else { "none" }
        );
        // the inner drawing is a panel scaled up by `big`
        let mut inner = String::new();
        draw_figure(
            &mut inner,
            figure,
            cx,
            figure.ground_height(cx),
            scale,
            [0.0, 0.0],
        );
        let _ = writeln!(
            svg,
            r#"<g transform="translate(0 30) scale({big})">{inner}</g></g>"#
        );
    }
    svg.push_str("</svg>\n");
    svg
}
