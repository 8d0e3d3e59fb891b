//! The belief models' losses in f64 (algorithms.md §14, §16): DFBT's direct transformer
//! forecast under the masked MSE, D-SAC's recursive model unrolled (its evaluation) and its
//! one-step + reconstruction training loss. Parameters by random directions
//! (`check_module`), the observed state and the actions element by element.
//!
//! The autoencoder's ReLUs are the kinks: every test point is redrawn until each ReLU
//! pre-activation is at least `RELU_MARGIN` from 0, and asserted.

use autograd::{Graph, Tensor};
use delayrl_tests::{check_module, rng, uniform};
use nn::Mlp;
use rl::belief::{
    BeliefConfig, BeliefKind, DirectForecaster, RecursiveForecaster, Windows, masked_mse,
};

use crate::losses::RELU_MARGIN;

const S: usize = 3;
const A: usize = 2;
const DELAY: usize = 4;
const B: usize = 2;

fn config(kind: BeliefKind) -> BeliefConfig {
    BeliefConfig {
        kind,
        delay: DELAY,
        state_dim: S,
        action_dim: A,
        ae_hidden: 5,
        latent: 4,
        d_model: 8,
        layers: 2,
        heads: 2,
        d_ff: 6,
        dropout: 0.0,
        dynamics_hidden: vec![6],
    }
}

/// min |pre-activation| over the ReLU layers of `mlp` at `x` `[N, d]` (all but a linear
/// output layer; with `relu_out`, the output layer too).
fn relu_margin(mlp: &Mlp<f64>, x: &Tensor<f64>, relu_out: bool) -> f64 {
    let mut g = Graph::inference();
    let mut h = g.constant(x.clone());
    let mut worst = f64::INFINITY;
    let n = mlp.layers.len();
    for (k, l) in mlp.layers.iter().enumerate() {
        let pre = l.forward(&mut g, h);
        if k + 1 < n || relu_out {
            worst = g.data(pre).iter().fold(worst, |w, v| w.min(v.abs()));
        }
        h = g.relu(pre);
    }
    worst
}

/// A window batch whose second window is cut after 2 positions (the episode ended).
fn windows(seed: u64) -> Windows<f64> {
    let mut r = rng(seed);
    let mut mask = Tensor::from_fn([B, DELAY, S], |_| 1.0);
    for h in 2..DELAY {
        for j in 0..S {
            mask.data_mut()[(DELAY + h) * S + j] = 0.0;
        }
    }
    Windows {
        s0: uniform(&mut r, &[B, S], -1.5, 1.5),
        prev: uniform(&mut r, &[B, S], -1.5, 1.5),
        actions: uniform(&mut r, &[B, DELAY, A], -1.0, 1.0),
        targets: uniform(&mut r, &[B, DELAY, S], -1.5, 1.5),
        mask,
        lengths: vec![DELAY, 2],
    }
}

#[test]
fn dfbt_direct_forecast_masked_mse() {
    let cfg = config(BeliefKind::Transformer);
    for seed in 0..200u64 {
        let w = windows(9300 + seed);
        let mut model: DirectForecaster<f64> = DirectForecaster::new(&cfg, &mut rng(9400 + seed));
        // the encoder's two ReLU layers at s0, the decoder's hidden ReLU at the latent forecasts
        let z_next = {
            let mut g = Graph::inference();
            let (s0, a) = (g.constant(w.s0.clone()), g.constant(w.actions.clone()));
            let z = model.encoder.forward(&mut g, s0);
            let wa = model.action_embed.forward(&mut g, a);
            let t = rl::belief::direct::state_action_tokens(&mut g, z, wa);
            let h = model.token.forward(&mut g, t);
            let h = model.trunk.forward(&mut g, h, None);
            let zn = model.head.forward(&mut g, h);
            let zn = g.reshape(zn, [B * DELAY, cfg.latent]);
            g.value(zn).to_tensor()
        };
        let dec_margin = {
            let mut g = Graph::inference();
            let x = g.constant(z_next);
            let pre = model.decoder.layers[0].forward(&mut g, x);
            g.data(pre)
                .iter()
                .fold(f64::INFINITY, |m, v| m.min(v.abs()))
        };
        if relu_margin(&model.encoder, &w.s0, true) < RELU_MARGIN || dec_margin < RELU_MARGIN {
            continue;
        }
        let (targets, mask) = (w.targets.clone(), w.mask.clone());
        check_module(
            "DFBT direct forecast, masked MSE",
            &mut model,
            |m, g, v| {
                let pred = m.forecast(g, v[0], v[1], None);
                masked_mse(g, pred, &targets, &mask)
            },
            &[w.s0.clone(), w.actions.clone()],
        );
        return;
    }
    panic!("no test point away from the ReLU kinks in 200 draws");
}

/// The latent states ẑ_1..ẑ_T of the recursive model, `[B·T, latent]`, and the inputs
/// [ẑ_i ; a_i] of its dynamics.
fn recursive_latents(m: &RecursiveForecaster<f64>, w: &Windows<f64>) -> (Tensor<f64>, Tensor<f64>) {
    let mut g = Graph::inference();
    let s0 = g.constant(w.s0.clone());
    let actions = g.constant(w.actions.clone());
    let mut z = m.encoder.forward(&mut g, s0);
    let (mut zs, mut inputs) = (Vec::new(), Vec::new());
    for i in 0..DELAY {
        let a = g.narrow(actions, 1, i, 1);
        let a = g.reshape(a, [B, A]);
        let za = g.concat_last(&[z, a]);
        inputs.push(za);
        z = m.dynamics.forward(&mut g, za);
        zs.push(z);
    }
    let zs = g.concat(&zs, 0);
    let inputs = g.concat(&inputs, 0);
    (g.value(zs).to_tensor(), g.value(inputs).to_tensor())
}

#[test]
fn d_sac_recursive_forecast_and_one_step_loss() {
    let cfg = config(BeliefKind::Recursive);
    for seed in 0..200u64 {
        let w = windows(9500 + seed);
        let mut model: RecursiveForecaster<f64> =
            RecursiveForecaster::new(&cfg, &mut rng(9600 + seed));
        let (zs, inputs) = recursive_latents(&model, &w);
        let z0 = {
            let mut g = Graph::inference();
            let s = g.constant(w.s0.clone());
            let z = model.encoder.forward(&mut g, s);
            g.value(z).to_tensor()
        };
        let margins = [
            relu_margin(&model.encoder, &w.s0, true),
            relu_margin(&model.dynamics, &inputs, false),
            relu_margin(&model.decoder, &zs, false),
            relu_margin(&model.decoder, &z0, false),
        ];
        if margins.iter().any(|&m| m < RELU_MARGIN) {
            continue;
        }
        let (targets, mask) = (w.targets.clone(), w.mask.clone());
        check_module(
            "D-SAC recursive forecast (unrolled), masked MSE",
            &mut model,
            |m, g, v| {
                let pred = m.forecast(g, v[0], v[1]);
                masked_mse(g, pred, &targets, &mask)
            },
            &[w.s0.clone(), w.actions.clone()],
        );
        let w2 = w.clone();
        check_module(
            "D-SAC one-step + reconstruction loss",
            &mut model,
            move |m, g, _| m.one_step_loss(g, &w2),
            &[],
        );
        return;
    }
    panic!("no test point away from the ReLU kinks in 200 draws");
}

/// DT-CORL's GRU belief unrolled along the actions, under the masked MSE of all positions.
#[test]
fn gru_forecast_masked_mse() {
    use rl::belief::GruForecaster;
    let cfg = config(BeliefKind::Gru);
    for seed in 0..200u64 {
        let w = windows(9700 + seed);
        let mut model: GruForecaster<f64> = GruForecaster::new(&cfg, &mut rng(9800 + seed));
        // the encoder's ReLUs at s0, the decoder's hidden ReLU at every hidden state
        let hs = {
            let mut g = Graph::inference();
            let (s0, a) = (g.constant(w.s0.clone()), g.constant(w.actions.clone()));
            let mut h = model.encoder.forward(&mut g, s0);
            let mut out = Vec::new();
            for i in 0..DELAY {
                let ai = g.narrow(a, 1, i, 1);
                let ai = g.reshape(ai, [B, A]);
                h = model.cell.forward(&mut g, ai, h);
                out.push(h);
            }
            let hs = g.concat(&out, 0);
            g.value(hs).to_tensor()
        };
        if relu_margin(&model.encoder, &w.s0, true) < RELU_MARGIN
            || relu_margin(&model.decoder, &hs, false) < RELU_MARGIN
        {
            continue;
        }
        let (targets, mask) = (w.targets.clone(), w.mask.clone());
        check_module(
            "GRU belief, masked MSE",
            &mut model,
            |m, g, v| {
                let pred = m.forecast(g, v[0], v[1]);
                masked_mse(g, pred, &targets, &mask)
            },
            &[w.s0.clone(), w.actions.clone()],
        );
        return;
    }
    panic!("no test point away from the ReLU kinks in 200 draws");
}
