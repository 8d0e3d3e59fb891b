//! AD-VI — value iteration with an auxiliary delay (Wu et al., ICML 2024, §4; algorithms.md
//! §12.1), exact on a finite MDP with two actions, by enumerating the true trajectories the
//! delayed agent cannot see.
//!
//! With delay δ the agent's state is x = (s_{t−δ}, a_{t−δ}, …, a_{t−1}); the true state s_t
//! and the next states follow from the known dynamics, so every expectation over the
//! delayed belief is a finite sum over the 2^… trajectories from s_{t−δ}:
//!
//! ```text
//! Q^τ      the optimal Q of the Δτ-delayed MDP (plain value iteration on x^τ)
//! AD-VI    Q^Δ(x, a) ← E_{trajectories | x, a} [ r(s_t, a) + γ (1 − d) Q^τ(x^τ', argmax_a' Q^Δ(x', a')) ]
//!          x' and x^τ' the long and short views one step on, from the same trajectory
//! optimum  Q^Δ*(x, a) = E [ r(s_t, a) + γ (1 − d) max_a' Q^Δ*(x', a') ]  (value iteration on x)
//! ```
//!
//! The AD-RL paper's claim (its Theorem 4.6, as we read it; the text was not available to
//! check): in a deterministic MDP AD-VI's fixed point is the optimal delayed Q for every
//! Δτ < Δ, while in stochastic MDPs it is biased, the more so the shorter Δτ.
//! rl/tests/ad_vi.rs checks the first against an independent enumeration.

/// The outcomes of an action: (probability, next state, reward, terminal).
pub type Outcomes = Vec<(f64, usize, f64, bool)>;

/// A finite MDP with two actions: `step(s, a)` lists its outcomes; terminal states have no
/// transitions of their own.
pub struct FiniteMdp {
    /// The number of states, numbered 0..`states`.
    pub states: usize,
    /// The initial-state distribution as (probability, state) pairs.
    pub initial: Vec<(f64, usize)>,
    /// The dynamics: `step(s, a)` gives the outcomes of action a ∈ {0, 1} in state s (empty for a
    /// terminal state).
    pub step: Box<dyn Fn(usize, usize) -> Outcomes>,
}

impl FiniteMdp {
    /// The AD-RL toy MDP of `kind` (envs::adrl_toy): states (k, last action) as 2k + last,
    /// or the two states of the stochastic kind.
    pub fn toy(kind: envs::ToyKind) -> FiniteMdp {
        match kind {
            envs::ToyKind::Deterministic => FiniteMdp {
                states: 2 * (envs::adrl_toy::HORIZON + 1),
                initial: vec![(1.0, 0)],
                step: Box::new(move |s, a| {
                    if s / 2 >= envs::adrl_toy::HORIZON {
                        return Vec::new();
                    }
                    envs::AdrlToy::transitions(kind, [s / 2, s % 2], a)
                        .into_iter()
                        .map(|(p, n, r, d)| (p, 2 * n[0] + n[1], r, d))
                        .collect()
                }),
            },
            envs::ToyKind::Stochastic { .. } => FiniteMdp {
                states: 2,
                initial: vec![(0.5, 0), (0.5, 1)],
                step: Box::new(move |s, a| {
                    envs::AdrlToy::transitions(kind, [s, 0], a)
                        .into_iter()
                        .map(|(p, n, r, d)| (p, n[0], r, d))
                        .collect()
                }),
            },
        }
    }
}

/// Q over the δ-delayed MDP's states x = (s, a_1 … a_δ) (the actions as bits, oldest in
/// the highest bit) and the two actions.
#[derive(Clone, Debug, PartialEq)]
pub struct DelayedQ {
    /// δ, the delay of the MDP this Q is over (the number of action bits in x).
    pub delay: usize,
    /// Q(x, ·) for both actions, indexed by [`DelayedQ::index`].
    pub q: Vec<[f64; 2]>,
}

impl DelayedQ {
    fn new(mdp: &FiniteMdp, delay: usize) -> Self {
        DelayedQ {
            delay,
            q: vec![[0.0; 2]; mdp.states << delay],
        }
    }
    /// The table index of x = (s, actions), `actions` holding the δ queued actions as bits (oldest
    /// in the highest bit).
    pub fn index(&self, s: usize, actions: usize) -> usize {
        (s << self.delay) | actions
    }
    /// Q(x, ·) for both actions at x = (s, actions).
    pub fn get(&self, s: usize, actions: usize) -> [f64; 2] {
        self.q[self.index(s, actions)]
    }
    /// argmax with ties to the lower action.
    pub fn greedy(&self, s: usize, actions: usize) -> usize {
        let q = self.get(s, actions);
        if q[1] > q[0] { 1 } else { 0 }
    }
}

/// One trajectory from x = (s, acts) under action a: its probability, the reward of (s_t, a),
/// whether that step ends the episode, and the states one step on of every delay.
struct Path {
    p: f64,
    reward: f64,
    done: bool,
    /// states[j] = s_{t−δ+1+j}, j = 0 … δ (the last is s_{t+1})
    states: Vec<usize>,
}

/// Every trajectory from x = (s, acts) with δ queued actions and then `a`; a trajectory
/// that ends before reaching s_t is cut (the delayed agent's episode is already over).
fn paths(mdp: &FiniteMdp, delay: usize, s: usize, acts: usize, a: usize) -> Vec<Path> {
    let mut out = Vec::new();
    let action = |j: usize| -> usize {
        if j < delay {
            (acts >> (delay - 1 - j)) & 1
        } else {
            a
        }
    };
    #[allow(clippy::too_many_arguments)]
    fn go(
        mdp: &FiniteMdp,
        delay: usize,
        j: usize,
        s: usize,
        p: f64,
        states: &mut Vec<usize>,
        action: &dyn Fn(usize) -> usize,
        out: &mut Vec<Path>,
    ) {
        for (q, next, r, done) in (mdp.step)(s, action(j)) {
            if q == 0.0 {
                continue;
            }
            states.push(next);
            if j == delay {
                out.push(Path {
                    p: p * q,
                    reward: r,
                    done,
                    states: states.clone(),
                });
            } else if !done {
                go(mdp, delay, j + 1, next, p * q, states, action, out);
            }
            states.pop();
        }
    }
    go(mdp, delay, 0, s, 1.0, &mut Vec::new(), &action, &mut out);
    out
}

/// The queued actions of the view one step on: drop the oldest, append `a`.
fn shift(acts: usize, a: usize, delay: usize) -> usize {
    if delay == 0 {
        0
    } else {
        ((acts << 1) | a) & ((1 << delay) - 1)
    }
}

/// The short view x^τ' one step on, from the long view's actions and a trajectory.
fn aux_next(acts: usize, a: usize, delay: usize, tau: usize, path: &Path) -> (usize, usize) {
    let all = shift(acts, a, delay);
    let short = all & ((1usize << tau) - 1);
    (path.states[delay - tau], short)
}

/// One in-place (Gauss–Seidel) sweep of a Bellman operator over every (s, a-history, a) of
/// `q`: Q(x, a) ← Σ_paths p (r + γ · boot), with `boot(q, next_x, path)` the bootstrap of a
/// path that does not end (next_x = its next delayed state). Returns the largest change.
fn bellman_sweep(
    mdp: &FiniteMdp,
    q: &mut DelayedQ,
    gamma: f64,
    boot: impl Fn(&DelayedQ, (usize, usize), usize, usize, &Path) -> f64,
) -> f64 {
    let delay = q.delay;
    let mut change = 0.0f64;
    // from the last states back: one sweep is the whole backward induction in an MDP whose
    // states only move forward (the deterministic toy), two confirm it
    for s in (0..mdp.states).rev() {
        for acts in 0..1usize << delay {
            for a in 0..2 {
                let mut v = 0.0;
                for path in paths(mdp, delay, s, acts, a) {
                    let next = (path.states[0], shift(acts, a, delay));
                    let b = if path.done {
                        0.0
                    } else {
                        boot(q, next, acts, a, &path)
                    };
                    v += path.p * (path.reward + gamma * b);
                }
                let i = q.index(s, acts);
                change = change.max((q.q[i][a] - v).abs());
                q.q[i][a] = v;
            }
        }
    }
    change
}

/// Value iteration on the δ-delayed MDP until the largest change is below `tol`: Q^δ*.
pub fn optimal_delayed_q(mdp: &FiniteMdp, delay: usize, gamma: f64, tol: f64) -> DelayedQ {
    let mut q = DelayedQ::new(mdp, delay);
    // the optimal operator: bootstrap max_a' Q^δ(x', a')
    let max_next = |q: &DelayedQ, next: (usize, usize), _: usize, _: usize, _: &Path| {
        let nq = q.get(next.0, next.1);
        nq[0].max(nq[1])
    };
    while bellman_sweep(mdp, &mut q, gamma, max_next) >= tol {}
    q
}

/// AD-VI: Q^τ by value iteration on the Δτ-delayed MDP, then the AD operator on Q^Δ until
/// the largest change is below `tol` (or `max_sweeps`). Returns (Q^Δ, Q^τ, sweeps).
pub fn ad_value_iteration(
    mdp: &FiniteMdp,
    delay: usize,
    tau: usize,
    gamma: f64,
    tol: f64,
    max_sweeps: usize,
) -> (DelayedQ, DelayedQ, usize) {
    assert!(tau < delay, "AD-VI needs Δτ < Δ");
    let q_tau = optimal_delayed_q(mdp, tau, gamma, tol);
    let mut q = DelayedQ::new(mdp, delay);
    // the AD operator: the next action greedy in Q^Δ at x', its value read from Q^τ at the
    // auxiliary state the same path gives
    let ad_next = |q: &DelayedQ, next: (usize, usize), acts: usize, a: usize, path: &Path| {
        let a_next = q.greedy(next.0, next.1);
        let (xs, xa) = aux_next(acts, a, delay, tau, path);
        q_tau.get(xs, xa)[a_next]
    };
    for sweep in 1..=max_sweeps {
        if bellman_sweep(mdp, &mut q, gamma, ad_next) < tol {
            return (q, q_tau, sweep);
        }
    }
    (q, q_tau, max_sweeps)
}

/// The expected discounted return of the greedy policy of `q` on the δ-delayed MDP, from
/// each delayed state (policy evaluation to `tol`).
pub fn greedy_value(mdp: &FiniteMdp, q: &DelayedQ, gamma: f64, tol: f64) -> Vec<f64> {
    let delay = q.delay;
    let mut v = vec![0.0; mdp.states << delay];
    loop {
        let mut change = 0.0f64;
        for s in (0..mdp.states).rev() {
            for acts in 0..1usize << delay {
                let a = q.greedy(s, acts);
                let mut value = 0.0;
                for path in paths(mdp, delay, s, acts, a) {
                    let boot = if path.done {
                        0.0
                    } else {
                        v[q.index(path.states[0], shift(acts, a, delay))]
                    };
                    value += path.p * (path.reward + gamma * boot);
                }
                let i = q.index(s, acts);
                change = change.max((v[i] - value).abs());
                v[i] = value;
            }
        }
        if change < tol {
            return v;
        }
    }
}
