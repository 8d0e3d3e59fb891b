//! Replays of hand-made transitions for the learners' unit tests.
#![allow(dead_code)]

use rl::replay::{ActionCoding, Columns, Replay, ReplayConfig, Row, ViewLayout};

/// One transition: (state, stored action, reward, next state, terminal).
pub type Tr = (Vec<f32>, Vec<f32>, f32, Vec<f32>, bool);

/// An undelayed replay (views = states) holding `ts`, each its own one-step episode, with
/// the columns a learner declares.
pub fn replay_of(ts: &[Tr], action: ActionCoding, columns: Columns) -> Replay {
    let mut r = Replay::new(ReplayConfig {
        capacity: ts.len(),
        state_dim: ts[0].0.len(),
        action,
        layout: ViewLayout::Constant {
            obs_delay: 0,
            action_delay: 0,
        },
        n_step: 1,
        n_step_uniform: false,
        gamma: 0.99,
        columns,
        prioritized: None,
        seed: 0,
    });
    for (s, a, reward, next, terminal) in ts {
        r.begin_episode(Vec::new(), false);
        r.push(&Row {
            state: s,
            action: a,
            reward: *reward,
            next_state: next,
            terminated: *terminal,
            truncated: !*terminal,
            sampleable: true,
            delays: [0; 3],
            next_delays: [0; 3],
            features: &[],
            next_features: &[],
        });
        r.end_episode();
    }
    r
}
