//! The compass-gait walker on a slope (Goswami, Thuilot & Espiau 1996; Garcia et al. 1998),
//! in closed form — spec: walkers.md §12. No contact solver: the swing phase is a 2-DOF ODE,
//! heel strike is an event located to 1e-12 s, and the impact is a linear map.
//!
//! Convention (§12.1): world x horizontal, downhill-forward; the slope descends at angle γ.
//! State `(θ_st, θ_sw, ω_st, ω_sw)`: each leg's angle from the world vertical, positive when
//! that leg's hip is ahead of its foot (foot-to-hip unit vector (sin θ, cos θ)). The hip
//! torque `u` enters as the generalised force (−u, +u).
//!
//! Two environments on the same model:
//! - [`CompassGait`] (§12.3): a hip torque every 10 ms, RK4 at 1 ms with event location;
//! - [`CompassGaitReturnMap`] (§12.4): one step per walking step, Tedrake-style — the
//!   observation is the Poincaré section just after heel strike, the action a constant hip
//!   torque for the coming step.
//!
//! [`find_fixed_point`] finds the period-one gait by Newton's method on the step-to-step map
//! and reports its period, step length and the map's eigenvalues; the tests check them
//! against the reference generated with sympy and tolerances of 1e-12.

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

use crate::core::{
    Action, Env, EnvError, EpisodeClock, Space, Step, check_continuous, check_state,
};
use crate::render::{Figure, Limb, Part};

/// Physical parameters (§12.2's classic walker by default).
#[derive(Clone, Debug, PartialEq)]
pub struct CompassGaitParams {
    /// Mass of each leg (kg), a point at distance `a` from the foot.
    pub leg_mass: f64,
    /// Hip mass (kg).
    pub hip_mass: f64,
    /// Foot to leg mass point (m).
    pub a: f64,
    /// Leg mass point to hip (m); the leg length is `a + b`.
    pub b: f64,
    /// Gravitational acceleration (m/s²), 9.81 by default.
    pub gravity: f64,
    /// Each leg's moment of inertia about its mass point (0 in the classic model).
    pub leg_inertia: f64,
}

impl Default for CompassGaitParams {
    fn default() -> Self {
        CompassGaitParams {
            leg_mass: 5.0,
            hip_mass: 10.0,
            a: 0.5,
            b: 0.5,
            gravity: 9.81,
            leg_inertia: 0.0,
        }
    }
}

/// `(θ_st, θ_sw, ω_st, ω_sw)`.
pub type GaitState = [f64; 4];

/// δ above which the heel-strike event is armed: mid-stance scuffing (the swing foot passing
/// through the slope near δ = 0) is ignored, as in the classic model (§12.1).
pub const ARMING_DELTA: f64 = 0.1;

impl CompassGaitParams {
    /// Leg length l = a + b (m), foot to hip.
    pub fn leg_length(&self) -> f64 {
        self.a + self.b
    }

    /// M(q) of §12.1.
    pub fn mass_matrix(&self, s: &GaitState) -> [[f64; 2]; 2] {
        let (m, l, a, b, inertia) = (
            self.leg_mass,
            self.leg_length(),
            self.a,
            self.b,
            self.leg_inertia,
        );
        let off = -m * b * l * (s[0] - s[1]).cos();
        [
            [(self.hip_mass + m) * l * l + m * a * a + inertia, off],
            [off, m * b * b + inertia],
        ]
    }

    /// q̈ from M q̈ + C q̇ + G = (−u, u).
    pub fn swing_acceleration(&self, s: &GaitState, hip_torque: f64) -> [f64; 2] {
        let (m, l, a, b, g) = (
            self.leg_mass,
            self.leg_length(),
            self.a,
            self.b,
            self.gravity,
        );
        let [th_st, th_sw, w_st, w_sw] = *s;
        let sin_delta = (th_st - th_sw).sin();
        let coriolis = [
            -m * b * l * sin_delta * w_sw * w_sw,
            m * b * l * sin_delta * w_st * w_st,
        ];
        let gravity = [
            -(m * a + m * l + self.hip_mass * l) * g * th_st.sin(),
            m * b * g * th_sw.sin(),
        ];
        let rhs = [
            -hip_torque - coriolis[0] - gravity[0],
            hip_torque - coriolis[1] - gravity[1],
        ];
        solve2(self.mass_matrix(s), rhs)
    }

    fn derivative(&self, s: &GaitState, hip_torque: f64) -> GaitState {
        let [acc_st, acc_sw] = self.swing_acceleration(s, hip_torque);
        [s[2], s[3], acc_st, acc_sw]
    }

    /// One classic RK4 step of length `h` with the torque held.
    pub fn rk4(&self, s: &GaitState, hip_torque: f64, h: f64) -> GaitState {
        let k1 = self.derivative(s, hip_torque);
        let k2 = self.derivative(&axpy(s, h / 2.0, &k1), hip_torque);
        let k3 = self.derivative(&axpy(s, h / 2.0, &k2), hip_torque);
        let k4 = self.derivative(&axpy(s, h, &k3), hip_torque);
        std::array::from_fn(|i| s[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
    }

    /// Heel strike (§12.1): plastic, no slip, the trailing foot leaves the ground. Angular
    /// momentum of the whole walker about the new stance foot and of the trailing leg about
    /// the hip are conserved, Q⁺ ω⁺ = Q⁻ ω⁻, then the legs swap labels. The leg inertia adds
    /// I·ω of each leg's own spin to both momenta.
    pub fn impact(&self, pre: &GaitState) -> GaitState {
        let (m, mh, l, a, b, inertia) = (
            self.leg_mass,
            self.hip_mass,
            self.leg_length(),
            self.a,
            self.b,
            self.leg_inertia,
        );
        let c = (pre[0] - pre[1]).cos();
        let q_plus = [
            [
                m * l * (l - b * c) + m * a * a + mh * l * l + inertia,
                m * b * (b - l * c) + inertia,
            ],
            [-m * b * l * c, m * b * b + inertia],
        ];
        let q_minus = [
            [
                (mh * l * l + 2.0 * m * a * l) * c - m * a * b + inertia,
                -m * a * b + inertia,
            ],
            [-m * a * b + inertia, 0.0],
        ];
        let momentum = [
            q_minus[0][0] * pre[2] + q_minus[0][1] * pre[3],
            q_minus[1][0] * pre[2] + q_minus[1][1] * pre[3],
        ];
        let [w_st, w_sw] = solve2(q_plus, momentum);
        [pre[1], pre[0], w_st, w_sw]
    }

    /// Kinetic energy ½ q̇ᵀ M(q) q̇ (J) of the swing-phase state `s`.
    pub fn kinetic_energy(&self, s: &GaitState) -> f64 {
        let mm = self.mass_matrix(s);
        let (w_st, w_sw) = (s[2], s[3]);
        0.5 * (mm[0][0] * w_st * w_st + 2.0 * mm[0][1] * w_st * w_sw + mm[1][1] * w_sw * w_sw)
    }

    /// Potential energy with the stance foot at height 0 (∂V/∂q = G of §12.1).
    pub fn potential_energy(&self, s: &GaitState) -> f64 {
        let (m, l) = (self.leg_mass, self.leg_length());
        let (cos_st, cos_sw) = (s[0].cos(), s[1].cos());
        self.gravity
            * (m * self.a * cos_st
                + self.hip_mass * l * cos_st
                + m * (l * cos_st - self.b * cos_sw))
    }

    /// Swing foot minus stance foot, (x, z).
    pub fn foot_to_foot(&self, s: &GaitState) -> [f64; 2] {
        let l = self.leg_length();
        [l * (s[0].sin() - s[1].sin()), l * (s[0].cos() - s[1].cos())]
    }

    /// Hip minus stance foot, (x, z).
    pub fn hip_from_stance_foot(&self, s: &GaitState) -> [f64; 2] {
        let l = self.leg_length();
        [l * s[0].sin(), l * s[0].cos()]
    }
}

fn axpy(s: &GaitState, h: f64, k: &GaitState) -> GaitState {
    std::array::from_fn(|i| s[i] + h * k[i])
}

fn solve2(m: [[f64; 2]; 2], r: [f64; 2]) -> [f64; 2] {
    let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    [
        (r[0] * m[1][1] - m[0][1] * r[1]) / det,
        (m[0][0] * r[1] - m[1][0] * r[0]) / det,
    ]
}

/// Why a walking step failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fall {
    /// The hip went below the stance foot (|θ_st| > π/2).
    HipBelowFoot,
    /// When the event armed (δ = 0.1) the swing foot was already below the slope.
    FailedStep,
    /// No heel strike within the time allowed.
    NoHeelStrike,
}

/// The swing phase in progress: integrates with RK4 and stops exactly at heel strike.
#[derive(Clone, Debug, PartialEq)]
pub struct Swing {
    /// `(θ_st, θ_sw, ω_st, ω_sw)` now (rad, rad/s).
    pub state: GaitState,
    /// Time since the last heel strike (s).
    pub time: f64,
    /// The heel-strike event is armed (δ has exceeded [`ARMING_DELTA`]).
    pub armed: bool,
}

/// How an [`Swing::advance`] ended.
#[derive(Clone, Debug, PartialEq)]
pub enum SwingEnd {
    /// The whole interval was integrated without an event.
    Elapsed,
    /// Heel strike after `after` seconds of the interval; `swing.state` is the pre-impact state.
    HeelStrike {
        /// Seconds into the interval at which the swing foot touched the slope.
        after: f64,
    },
    /// The walker fell during the interval; how is in the [`Fall`].
    Fell(Fall),
}

/// Heel strike happens when the swing foot reaches the slope from above: its height over the
/// slope is 2l·sin(δ/2)·sin(γ − σ/2)/cos γ with σ = θ_st + θ_sw, so with δ > 0 the event is
/// σ − 2γ crossing zero upwards.
fn strike_function(s: &GaitState, slope: f64) -> f64 {
    s[0] + s[1] - 2.0 * slope
}

impl Swing {
    /// A swing phase starting just after a heel strike.
    pub fn new(state: GaitState) -> Self {
        Swing {
            state,
            time: 0.0,
            armed: state[0] - state[1] > ARMING_DELTA,
        }
    }

    /// Integrates up to `duration` seconds with RK4 steps of at most `h`, holding the torque;
    /// stops at a heel strike (located by the Illinois method on the RK4 step length to
    /// 1e-13 s) or a fall. `max_swing_time` bounds the time since the last heel strike.
    pub fn advance(
        &mut self,
        params: &CompassGaitParams,
        slope: f64,
        hip_torque: f64,
        duration: f64,
        h: f64,
        max_swing_time: f64,
    ) -> SwingEnd {
        let mut elapsed = 0.0;
        while elapsed < duration {
            // the last sub-step is shortened to land exactly on `duration`
            let dt = h.min(duration - elapsed);
            let next = params.rk4(&self.state, hip_torque, dt);
            if self.armed
                && strike_function(&self.state, slope) < 0.0
                && strike_function(&next, slope) >= 0.0
            {
                let tau = locate_event(
                    |tau| strike_function(&params.rk4(&self.state, hip_torque, tau), slope),
                    dt,
                );
                self.state = params.rk4(&self.state, hip_torque, tau);
                self.time += tau;
                return SwingEnd::HeelStrike {
                    after: elapsed + tau,
                };
            }
            self.state = next;
            self.time += dt;
            elapsed += dt;
            if self.state[0].abs() > std::f64::consts::FRAC_PI_2 {
                return SwingEnd::Fell(Fall::HipBelowFoot);
            }
            if !self.armed && self.state[0] - self.state[1] > ARMING_DELTA {
                self.armed = true;
                if strike_function(&self.state, slope) >= 0.0 {
                    return SwingEnd::Fell(Fall::FailedStep);
                }
            }
            if self.time > max_swing_time {
                return SwingEnd::Fell(Fall::NoHeelStrike);
            }
        }
        SwingEnd::Elapsed
    }
}

/// The root in (0, h] of `f`, with f(0) < 0 ≤ f(h): Illinois-modified regula falsi.
fn locate_event(f: impl Fn(f64) -> f64, h: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, h);
    let (mut f_lo, mut f_hi) = (f(lo), f(hi));
    let mut side = 0;
    for _ in 0..200 {
        if f_hi == 0.0 || hi - lo < 1e-13 {
            break;
        }
        let mid = (lo * f_hi - hi * f_lo) / (f_hi - f_lo);
        let mid = if mid > lo && mid < hi {
            mid
        } else {
            0.5 * (lo + hi)
        };
        let f_mid = f(mid);
        if f_mid < 0.0 {
            lo = mid;
            f_lo = f_mid;
            if side == -1 {
                f_hi *= 0.5;
            }
            side = -1;
        } else {
            hi = mid;
            f_hi = f_mid;
            if side == 1 {
                f_lo *= 0.5;
            }
            side = 1;
        }
    }
    hi
}

/// One walking step of the step-to-step map.
#[derive(Clone, Debug, PartialEq)]
pub struct WalkingStep {
    /// State just before heel strike (legs still labelled as during the step).
    pub pre_impact: GaitState,
    /// State just after heel strike, with the legs' labels swapped: the start of the next step.
    pub post_impact: GaitState,
    /// Duration of the step, from the previous heel strike to this one (s).
    pub period: f64,
    /// Distance between the feet at heel strike, along the slope (m).
    pub step_length: f64,
}

/// Integration step of the map and the environments (s).
pub const RK4_STEP: f64 = 1e-3;
/// The longest swing phase before it counts as a fall (s).
pub const MAX_SWING_TIME: f64 = 3.0;

/// The step-to-step map from a post-impact state, holding `hip_torque` for the whole step.
pub fn walking_step(
    params: &CompassGaitParams,
    slope: f64,
    post_impact: &GaitState,
    hip_torque: f64,
) -> Result<WalkingStep, Fall> {
    let mut swing = Swing::new(*post_impact);
    match swing.advance(
        params,
        slope,
        hip_torque,
        f64::INFINITY,
        RK4_STEP,
        MAX_SWING_TIME,
    ) {
        SwingEnd::HeelStrike { .. } => {
            let pre = swing.state;
            let [dx, dz] = params.foot_to_foot(&pre);
            Ok(WalkingStep {
                pre_impact: pre,
                post_impact: params.impact(&pre),
                period: swing.time,
                step_length: dx.hypot(dz),
            })
        }
        SwingEnd::Fell(fall) => Err(fall),
        SwingEnd::Elapsed => unreachable!("an unbounded advance ends with an event"),
    }
}

/// The Poincaré section just after heel strike, (θ_st, ω_st, ω_sw); θ_sw = 2γ − θ_st there.
pub fn section(state: &GaitState) -> [f64; 3] {
    [state[0], state[2], state[3]]
}

/// The post-impact state on slope `slope` with section coordinates `x`.
pub fn from_section(x: &[f64; 3], slope: f64) -> GaitState {
    [x[0], 2.0 * slope - x[0], x[1], x[2]]
}

/// A period-one gait with its local stability.
#[derive(Clone, Debug)]
pub struct FixedPoint {
    /// The walking step from the fixed point (its post-impact state is the fixed point itself).
    pub step: WalkingStep,
    /// Jacobian of the section map at the fixed point (central differences).
    pub jacobian: [[f64; 3]; 3],
    /// Its eigenvalues (re, im).
    pub eigenvalues: Vec<(f64, f64)>,
}

impl FixedPoint {
    /// Spectral radius of the section map's Jacobian: the gait is locally stable when it is < 1.
    pub fn max_abs_eigenvalue(&self) -> f64 {
        self.eigenvalues
            .iter()
            .map(|(re, im)| re.hypot(*im))
            .fold(0.0, f64::max)
    }
}

/// Newton's method on P(x) − x over the 3-D section, from `guess` (a post-impact state; its
/// θ_sw is ignored). Converges to whichever period-one gait is near: the unstable branch
/// too, so start from a passive walk's settled state for the stable gait.
pub fn find_fixed_point(
    params: &CompassGaitParams,
    slope: f64,
    guess: &GaitState,
    hip_torque: f64,
) -> Result<FixedPoint, String> {
    let map = |x: &[f64; 3]| -> Result<[f64; 3], String> {
        walking_step(params, slope, &from_section(x, slope), hip_torque)
            .map(|s| section(&s.post_impact))
            .map_err(|fall| format!("the step from {x:?} fails: {fall:?}"))
    };
    let jacobian = |x: &[f64; 3]| -> Result<[[f64; 3]; 3], String> {
        // central differences; ε balances truncation (ε²) against the map's round-off (1e-15/ε)
        let eps = 1e-6;
        let mut jac = [[0.0; 3]; 3];
        for j in 0..3 {
            let (mut plus, mut minus) = (*x, *x);
            plus[j] += eps;
            minus[j] -= eps;
            let (fp, fm) = (map(&plus)?, map(&minus)?);
            for i in 0..3 {
                jac[i][j] = (fp[i] - fm[i]) / (2.0 * eps);
            }
        }
        Ok(jac)
    };
    let mut x = section(guess);
    for _ in 0..50 {
        let residual = sub3(&map(&x)?, &x);
        let norm = residual.iter().map(|r| r.abs()).fold(0.0, f64::max);
        if norm < 1e-13 {
            break;
        }
        let mut jac = jacobian(&x)?;
        for (i, row) in jac.iter_mut().enumerate() {
            row[i] -= 1.0;
        }
        let delta = solve3(jac, residual).ok_or("singular Newton system")?;
        x = sub3(&x, &delta);
    }
    let step = walking_step(params, slope, &from_section(&x, slope), hip_torque)
        .map_err(|fall| format!("the fixed point fails: {fall:?}"))?;
    let residual = sub3(&section(&step.post_impact), &x);
    if residual.iter().any(|r| r.abs() > 1e-10) {
        return Err(format!("Newton did not converge (residual {residual:?})"));
    }
    let jacobian = jacobian(&x)?;
    let matrix = faer::Mat::<f64>::from_fn(3, 3, |i, j| jacobian[i][j]);
    let eigenvalues = matrix
        .eigenvalues()
        .map_err(|e| format!("eigenvalues: {e:?}"))?
        .iter()
        .map(|z| (z.re, z.im))
        .collect();
    Ok(FixedPoint {
        step,
        jacobian,
        eigenvalues,
    })
}

fn sub3(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| a[i] - b[i])
}

/// Gaussian elimination with partial pivoting; `None` if singular.
fn solve3(mut m: [[f64; 3]; 3], mut r: [f64; 3]) -> Option<[f64; 3]> {
    for col in 0..3 {
        let pivot = (col..3).max_by(|&i, &j| m[i][col].abs().total_cmp(&m[j][col].abs()))?;
        if m[pivot][col].abs() < 1e-300 {
            return None;
        }
        m.swap(col, pivot);
        r.swap(col, pivot);
        let pivot_row = m[col];
        for row in col + 1..3 {
            let f = m[row][col] / pivot_row[col];
            for (entry, pivot_entry) in m[row].iter_mut().zip(&pivot_row).skip(col) {
                *entry -= f * pivot_entry;
            }
            r[row] -= f * r[col];
        }
    }
    let mut x = [0.0; 3];
    for row in (0..3).rev() {
        let tail: f64 = (row + 1..3).map(|k| m[row][k] * x[k]).sum();
        x[row] = (r[row] - tail) / m[row][row];
    }
    Some(x)
}

/// The stable passive gait on `slope`: walk passively from a nominal post-impact state until
/// it settles (the gait attracts with |λ| ≈ 0.6), then polish with Newton.
pub fn passive_gait(params: &CompassGaitParams, slope: f64) -> Result<FixedPoint, String> {
    // near the 3° gait of §12.2; the walk converges to the stable gait for 1° to 4°
    let mut state = from_section(&[-0.22, 1.09, 0.38], slope);
    for _ in 0..30 {
        state = walking_step(params, slope, &state, 0.0)
            .map_err(|fall| format!("the passive walker falls on slope {slope} rad: {fall:?}"))?
            .post_impact;
    }
    find_fixed_point(params, slope, &state, 0.0)
}

/// Reset noise of both environments (§12.3's choices): U(±0.02) on angles, U(±0.1) on rates.
const ANGLE_NOISE: f64 = 0.02;
const RATE_NOISE: f64 = 0.1;

fn parse_action(env: &str, action: &Action, max_torque: f64) -> Result<f64, EnvError> {
    check_continuous(env, action, 1)?;
    // documented rule: a finite torque outside the bounds is clipped, as Pendulum's
    Ok(action.to_f64()[0].clamp(-max_torque, max_torque))
}

/// Settings of [`CompassGait`]; the default is the classic walker on a 3° slope, 1,000 steps.
#[derive(Clone, Debug)]
pub struct CompassGaitConfig {
    /// Physical parameters (default: §12.2's classic walker).
    pub params: CompassGaitParams,
    /// Slope angle γ (rad); 3° by default.
    pub slope: f64,
    /// Time limit in control steps of [`CONTROL_PERIOD`] (default 1,000, i.e. 10 s).
    pub max_episode_steps: Option<usize>,
}

impl Default for CompassGaitConfig {
    fn default() -> Self {
        CompassGaitConfig {
            params: CompassGaitParams::default(),
            slope: 3f64.to_radians(),
            max_episode_steps: Some(1000),
        }
    }
}

fn validate(env: &str, params: &CompassGaitParams, slope: f64) -> Result<(), EnvError> {
    let positive = [
        params.leg_mass,
        params.hip_mass,
        params.a,
        params.b,
        params.gravity,
    ];
    if positive.iter().any(|v| !(v.is_finite() && *v > 0.0))
        || !params.leg_inertia.is_finite()
        || params.leg_inertia < 0.0
    {
        return Err(EnvError::InvalidConfig {
            env: env.into(),
            message: format!(
                "masses, lengths and gravity must be positive, inertia ≥ 0: {params:?}"
            ),
        });
    }
    if !(slope > 0.0 && slope < 0.2) {
        return Err(EnvError::InvalidConfig {
            env: env.into(),
            message: format!("slope must be in (0, 0.2) rad, got {slope}"),
        });
    }
    Ok(())
}

/// The compass gait with a hip torque every 10 ms (§12.3).
///
/// Observation `(θ_st, θ_sw, ω_st, ω_sw)`; action a hip torque in [−5, 5] N m (a finite value
/// outside is clipped); reward = the hip's forward progress in the step (m) − 1e-3·u²·dt; a
/// fall (hip below the stance foot, a failed step, or no heel strike for 3 s) terminates with
/// reward −1; 1,000 steps. Reset: the passive gait's post-impact state on the configured slope
/// plus U(±0.02) on angles and U(±0.1) on rates. [`CompassGait::last_section`] exposes the
/// Poincaré section of the latest heel strike for return-map learners.
pub struct CompassGait {
    cfg: CompassGaitConfig,
    passive: GaitState,
    swing: Swing,
    /// World (x, z) of the stance foot (m), to measure the hip's progress and to draw.
    stance_foot: [f64; 2],
    last_section: Option<[f64; 3]>,
    heel_strikes: usize,
    rng: Xoshiro256PlusPlus,
    clock: EpisodeClock,
}

/// Time between two actions of [`CompassGait`] (s): 10 RK4 steps of [`RK4_STEP`].
pub const CONTROL_PERIOD: f64 = 0.01;
const MAX_TORQUE: f64 = 5.0;
const NAME: &str = "CompassGait";

impl CompassGait {
    /// Builds the env and finds the passive gait its resets are drawn around; it must be reset
    /// before the first step. Errors if a mass, length or gravity is not positive, the inertia is
    /// negative, the slope is outside (0, 0.2) rad, or no passive gait is found on the slope.
    pub fn new(cfg: CompassGaitConfig) -> Result<Self, EnvError> {
        validate(NAME, &cfg.params, cfg.slope)?;
        let passive = passive_gait(&cfg.params, cfg.slope)
            .map_err(|message| EnvError::InvalidConfig {
                env: NAME.into(),
                message,
            })?
            .step
            .post_impact;
        let clock = EpisodeClock::new(cfg.max_episode_steps);
        Ok(CompassGait {
            cfg,
            passive,
            swing: Swing::new(passive),
            stance_foot: [0.0; 2],
            last_section: None,
            heel_strikes: 0,
            rng: Xoshiro256PlusPlus::seed_from_u64(0),
            clock,
        })
    }

    /// The passive gait's post-impact state the resets are drawn around.
    pub fn passive_state(&self) -> GaitState {
        self.passive
    }

    /// The Poincaré section (θ_st, ω_st, ω_sw) just after the latest heel strike of the
    /// episode, if there was one.
    pub fn last_section(&self) -> Option<[f64; 3]> {
        self.last_section
    }

    /// Heel strikes so far in the episode.
    pub fn heel_strikes(&self) -> usize {
        self.heel_strikes
    }

    fn hip_x(&self) -> f64 {
        self.stance_foot[0] + self.cfg.params.hip_from_stance_foot(&self.swing.state)[0]
    }

    fn observe(&self) -> Vec<f32> {
        self.swing.state.iter().map(|&v| v as f32).collect()
    }
}

/// The walker at `state` with its stance foot at `stance_foot` (world), after `heel_strikes`
/// steps (the legs' colours alternate), over the ground line (point, downhill slope).
fn draw(
    params: &CompassGaitParams,
    state: &GaitState,
    stance_foot: [f64; 2],
    heel_strikes: usize,
    ground: ([f64; 2], f64),
    seconds_per_step: Option<f64>,
) -> Figure {
    let foot = stance_foot;
    let [hx, hz] = params.hip_from_stance_foot(state);
    let hip = [foot[0] + hx, foot[1] + hz];
    let [dx, dz] = params.foot_to_foot(state);
    let swing_foot = [foot[0] + dx, foot[1] + dz];
    let leg = |a, b, part| Limb {
        a,
        b,
        radius: 0.015,
        part,
    };
    // which leg is the stance leg alternates: colour by the physical leg
    let (stance_part, swing_part) = if heel_strikes.is_multiple_of(2) {
        (Part::Right, Part::Left)
    } else {
        (Part::Left, Part::Right)
    };
    Figure {
        limbs: vec![
            leg(foot, hip, stance_part),
            leg(hip, swing_foot, swing_part),
            Limb {
                a: hip,
                b: hip,
                radius: 0.05,
                part: Part::Trunk,
            },
        ],
        ground_point: ground.0,
        ground_slope: ground.1,
        seconds_per_step,
    }
}

impl Env for CompassGait {
    fn name(&self) -> &str {
        NAME
    }
    /// The two legs and the hip mass; the slope through the first stance foot.
    fn figure(&self) -> Option<Figure> {
        Some(draw(
            &self.cfg.params,
            &self.swing.state,
            self.stance_foot,
            self.heel_strikes,
            ([0.0, 0.0], self.cfg.slope),
            Some(CONTROL_PERIOD),
        ))
    }
    fn observation_space(&self) -> Space {
        Space::unbounded(4)
    }
    fn action_space(&self) -> Space {
        Space::symmetric(MAX_TORQUE, 1)
    }
    fn reset(&mut self, seed: Option<u64>) -> Vec<f32> {
        if let Some(s) = seed {
            self.rng = Xoshiro256PlusPlus::seed_from_u64(s);
        }
        let mut state = self.passive;
        for (i, v) in state.iter_mut().enumerate() {
            let noise = if i < 2 { ANGLE_NOISE } else { RATE_NOISE };
            *v += self.rng.random_range(-noise..noise);
        }
        self.swing = Swing::new(state);
        self.stance_foot = [0.0; 2];
        self.last_section = None;
        self.heel_strikes = 0;
        self.clock.reset();
        self.observe()
    }
    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        self.clock.check(NAME)?;
        let u = parse_action(NAME, action, MAX_TORQUE)?;
        let params = &self.cfg.params;
        let hip_before = self.hip_x();
        let mut remaining = CONTROL_PERIOD;
        let mut fell = false;
        // at most one heel strike fits in 10 ms (re-arming needs δ to sweep past 0.1)
        while remaining > 1e-15 {
            match self.swing.advance(
                params,
                self.cfg.slope,
                u,
                remaining,
                RK4_STEP,
                MAX_SWING_TIME,
            ) {
                SwingEnd::Elapsed => break,
                SwingEnd::HeelStrike { after } => {
                    let pre = self.swing.state;
                    let [dx, dz] = params.foot_to_foot(&pre);
                    self.stance_foot = [self.stance_foot[0] + dx, self.stance_foot[1] + dz];
                    let post = params.impact(&pre);
                    self.last_section = Some(section(&post));
                    self.heel_strikes += 1;
                    self.swing = Swing::new(post);
                    remaining -= after;
                }
                SwingEnd::Fell(_) => {
                    fell = true;
                    break;
                }
            }
        }
        let reward = if fell {
            -1.0
        } else {
            self.hip_x() - hip_before - 1e-3 * u * u * CONTROL_PERIOD
        };
        let truncated = self.clock.tick(fell);
        Ok(Step {
            obs: self.observe(),
            reward,
            terminated: fell,
            truncated,
        })
    }
    /// `(θ_st, θ_sw, ω_st, ω_sw, time since heel strike, armed 0/1)`.
    fn state(&self) -> Vec<f64> {
        let s = &self.swing;
        vec![
            s.state[0],
            s.state[1],
            s.state[2],
            s.state[3],
            s.time,
            f64::from(u8::from(s.armed)),
        ]
    }
    fn set_state(&mut self, state: &[f64]) -> Result<(), EnvError> {
        check_state(NAME, state, 6)?;
        if state[4] < 0.0 || (state[5] != 0.0 && state[5] != 1.0) {
            return Err(EnvError::InvalidState {
                env: NAME.into(),
                message: format!("time must be ≥ 0 and armed 0 or 1, got {state:?}"),
            });
        }
        self.swing = Swing {
            state: [state[0], state[1], state[2], state[3]],
            time: state[4],
            armed: state[5] == 1.0,
        };
        self.stance_foot = [0.0; 2];
        self.last_section = None;
        self.heel_strikes = 0;
        self.clock.reset();
        Ok(())
    }
    fn max_episode_steps(&self) -> Option<usize> {
        self.cfg.max_episode_steps
    }
}

/// Settings of [`CompassGaitReturnMap`]; the default is the classic walker on 3° ± 1°, 100
/// steps.
#[derive(Clone, Debug)]
pub struct ReturnMapConfig {
    /// Physical parameters (default: §12.2's classic walker).
    pub params: CompassGaitParams,
    /// Nominal slope γ₀ (rad); its passive gait is the target x*.
    pub slope: f64,
    /// Each step's slope is γ₀ + U(±slope_noise) (rad).
    pub slope_noise: f64,
    /// Time limit in walking steps (default 100).
    pub max_episode_steps: Option<usize>,
}

impl Default for ReturnMapConfig {
    fn default() -> Self {
        ReturnMapConfig {
            params: CompassGaitParams::default(),
            slope: 3f64.to_radians(),
            slope_noise: 1f64.to_radians(),
            max_episode_steps: Some(100),
        }
    }
}

/// The return-map environment of §12.4: one environment step per walking step.
///
/// Observation x_n = (θ_st, ω_st, ω_sw) just after heel strike; action a constant hip torque
/// in [−2, 2] N m for the coming step (clipped; 0 is the passive walker); reward
/// −‖x_{n+1} − x*‖² with x* the nominal slope's passive gait; a fall gives −10 and terminates;
/// each step's slope is drawn from γ₀ + U(±Δγ); 100 steps. Reset: x* plus U(±0.02) on θ_st
/// and U(±0.1) on the rates.
pub struct CompassGaitReturnMap {
    cfg: ReturnMapConfig,
    target: [f64; 3],
    state: GaitState,
    /// Where the stance foot is (world; for the picture only) and the steps taken.
    stance_foot: [f64; 2],
    heel_strikes: usize,
    rng: Xoshiro256PlusPlus,
    clock: EpisodeClock,
}

const MAP_NAME: &str = "CompassGaitReturnMap";
const MAP_MAX_TORQUE: f64 = 2.0;

impl CompassGaitReturnMap {
    /// Builds the env and finds the target x* (the passive gait on the nominal slope); it must be
    /// reset before the first step. Errors as [`CompassGait::new`] does, and if `slope_noise` is
    /// not in [0, slope).
    pub fn new(cfg: ReturnMapConfig) -> Result<Self, EnvError> {
        validate(MAP_NAME, &cfg.params, cfg.slope)?;
        if !(cfg.slope_noise >= 0.0 && cfg.slope_noise < cfg.slope) {
            return Err(EnvError::InvalidConfig {
                env: MAP_NAME.into(),
                message: format!("slope noise must be in [0, slope), got {}", cfg.slope_noise),
            });
        }
        let passive =
            passive_gait(&cfg.params, cfg.slope).map_err(|message| EnvError::InvalidConfig {
                env: MAP_NAME.into(),
                message,
            })?;
        let state = passive.step.post_impact;
        Ok(CompassGaitReturnMap {
            target: section(&state),
            state,
            stance_foot: [0.0; 2],
            heel_strikes: 0,
            rng: Xoshiro256PlusPlus::seed_from_u64(0),
            clock: EpisodeClock::new(cfg.max_episode_steps),
            cfg,
        })
    }

    /// x*, the nominal slope's passive gait on the section.
    pub fn target(&self) -> [f64; 3] {
        self.target
    }

    fn observe(&self) -> Vec<f32> {
        section(&self.state).iter().map(|&v| v as f32).collect()
    }
}

impl Env for CompassGaitReturnMap {
    fn name(&self) -> &str {
        MAP_NAME
    }
    /// The walker just after each heel strike (one frame per footstep); the ground drawn is
    /// the nominal slope through the stance foot.
    fn figure(&self) -> Option<Figure> {
        Some(draw(
            &self.cfg.params,
            &self.state,
            self.stance_foot,
            self.heel_strikes,
            (self.stance_foot, self.cfg.slope),
            None,
        ))
    }
    fn observation_space(&self) -> Space {
        Space::unbounded(3)
    }
    fn action_space(&self) -> Space {
        Space::symmetric(MAP_MAX_TORQUE, 1)
    }
    fn reset(&mut self, seed: Option<u64>) -> Vec<f32> {
        if let Some(s) = seed {
            self.rng = Xoshiro256PlusPlus::seed_from_u64(s);
        }
        let x = [
            self.target[0] + self.rng.random_range(-ANGLE_NOISE..ANGLE_NOISE),
            self.target[1] + self.rng.random_range(-RATE_NOISE..RATE_NOISE),
            self.target[2] + self.rng.random_range(-RATE_NOISE..RATE_NOISE),
        ];
        self.state = from_section(&x, self.cfg.slope);
        self.stance_foot = [0.0; 2];
        self.heel_strikes = 0;
        self.clock.reset();
        self.observe()
    }
    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        self.clock.check(MAP_NAME)?;
        let u = parse_action(MAP_NAME, action, MAP_MAX_TORQUE)?;
        let noise = self.cfg.slope_noise;
        let slope = self.cfg.slope
            + if noise > 0.0 {
                self.rng.random_range(-noise..noise)
            } else {
                0.0
            };
        let (reward, terminated) = match walking_step(&self.cfg.params, slope, &self.state, u) {
            Ok(step) => {
                let [dx, dz] = self.cfg.params.foot_to_foot(&step.pre_impact);
                self.stance_foot = [self.stance_foot[0] + dx, self.stance_foot[1] + dz];
                self.heel_strikes += 1;
                self.state = step.post_impact;
                let error = sub3(&section(&self.state), &self.target);
                (-error.iter().map(|e| e * e).sum::<f64>(), false)
            }
            Err(_) => (-10.0, true),
        };
        let truncated = self.clock.tick(terminated);
        Ok(Step {
            obs: self.observe(),
            reward,
            terminated,
            truncated,
        })
    }
    /// The post-impact state `(θ_st, θ_sw, ω_st, ω_sw)`.
    fn state(&self) -> Vec<f64> {
        self.state.to_vec()
    }
    fn set_state(&mut self, state: &[f64]) -> Result<(), EnvError> {
        check_state(MAP_NAME, state, 4)?;
        self.state.copy_from_slice(state);
        self.stance_foot = [0.0; 2];
        self.heel_strikes = 0;
        self.clock.reset();
        Ok(())
    }
    fn max_episode_steps(&self) -> Option<usize> {
        self.cfg.max_episode_steps
    }
}
