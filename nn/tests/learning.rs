//! Learning sanity on seeded runs with real thresholds: a regression, XOR, and a transformer
//! copy task (output the token k positions back: the skill a delay belief model needs).
//! Each was run on seeds 0–4 when written (all pass); CI runs the seeds listed in each test.

use autograd::{Graph, Tensor};
use nn::heads;
use nn::optim::{Adam, AdamConfig, Optimizer};
use nn::{
    Activation, AttentionMask, BlockConfig, Embedding, Init, LearnedPositions, Linear, Mlp,
    MlpConfig, TransformerEncoder, impl_module,
};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

fn fit_sin(seed: u64) -> f64 {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut net: Mlp = MlpConfig::new(&[1, 64, 64, 1])
        .hidden(Activation::Tanh)
        .build(&mut rng);
    let mut opt = Adam::new(&net, AdamConfig::lr(3e-3));
    let pi = std::f32::consts::PI;
    let (xs, ys) = {
        let x: Vec<f32> = (0..256)
            .map(|i| -pi + 2.0 * pi * i as f32 / 255.0)
            .collect();
        let y: Vec<f32> = x.iter().map(|v| v.sin()).collect();
        (Tensor::from_vec([256, 1], x), Tensor::from_vec([256, 1], y))
    };
    for _ in 0..2000 {
        let grads = {
            let mut g = Graph::new();
            let x = g.constant_ref(&xs);
            let out = net.forward(&mut g, x);
            let t = g.constant_ref(&ys);
            let l = g.mse(out, t);
            g.backward(l)
        };
        opt.step(&mut net, &grads);
    }
    // held-out points between the training grid
    let test_x: Vec<f32> = (0..255)
        .map(|i| -pi + 2.0 * pi * (i as f32 + 0.5) / 255.0)
        .collect();
    let mut g = Graph::inference();
    let x = g.constant(Tensor::from_vec([255, 1], test_x.clone()));
    let out = net.forward(&mut g, x);
    g.data(out)
        .iter()
        .zip(&test_x)
        .map(|(p, x)| ((p - x.sin()) as f64).powi(2))
        .sum::<f64>()
        / 255.0
}

#[test]
fn mlp_fits_sin() {
    for seed in [0, 1] {
        let mse = fit_sin(seed);
        assert!(mse < 1e-3, "seed {seed}: held-out MSE {mse:.2e} >= 1e-3");
    }
}

#[test]
fn mlp_learns_xor() {
    for seed in 0..5 {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let mut net: Mlp = MlpConfig::new(&[2, 8, 2])
            .hidden(Activation::Tanh)
            .build(&mut rng);
        let mut opt = Adam::new(&net, AdamConfig::lr(0.05));
        let x = Tensor::<f32>::from_f64([4, 2], &[0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 1.0, 1.0]);
        let labels = [0usize, 1, 1, 0];
        let mut loss = f32::INFINITY;
        for _ in 0..300 {
            let grads = {
                let mut g = Graph::new();
                let xv = g.constant_ref(&x);
                let logits = net.forward(&mut g, xv);
                let lp = heads::categorical_log_prob(&mut g, logits, &labels);
                let m = g.mean(lp);
                let l = g.neg(m);
                loss = g.item(l);
                g.backward(l)
            };
            opt.step(&mut net, &grads);
        }
        let mut g = Graph::inference();
        let xv = g.constant_ref(&x);
        let logits = net.forward(&mut g, xv);
        assert_eq!(
            heads::greedy(g.data(logits), 2),
            labels,
            "seed {seed}: XOR not learned (loss {loss})"
        );
        assert!(loss < 0.05, "seed {seed}: cross-entropy {loss}");
    }
}

/// Embedding + learned positions -> causal transformer -> per-position logits.
struct CopyModel {
    embed: Embedding,
    positions: LearnedPositions,
    encoder: TransformerEncoder,
    head: Linear,
}
impl_module!(f32: CopyModel { embed, positions, encoder, head });

const VOCAB: usize = 8;
const SEQ: usize = 12;
const LAG: usize = 3;

impl CopyModel {
    fn logits<'a>(&'a self, g: &mut Graph<'a>, tokens: &[usize], batch: usize) -> autograd::Var {
        let x = self.embed.forward(g, tokens, &[batch, SEQ]);
        let x = self.positions.forward(g, x);
        let h = self.encoder.forward(g, x, AttentionMask::causal(), None);
        self.head.forward(g, h)
    }
}

/// Accuracy on fresh sequences after training with the given seed.
fn copy_task(seed: u64) -> f64 {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let d = 32;
    let cfg = BlockConfig {
        dropout: 0.0,
        ..BlockConfig::new(d, 4, 64)
    };
    let mut model = CopyModel {
        embed: Embedding::new(VOCAB, d, &mut rng),
        positions: LearnedPositions::new(SEQ, d, &mut rng),
        encoder: TransformerEncoder::new(2, &cfg, &mut rng),
        head: Linear::new(d, VOCAB, true, Init::TorchDefault, &mut rng),
    };
    let mut opt = Adam::new(&model, AdamConfig::lr(3e-3));
    let batch = 32;
    // only positions t >= LAG have a target x[t - LAG]
    let targets = |tok: &[usize]| -> (Vec<usize>, Vec<usize>) {
        let mut rows = Vec::new();
        let mut labels = Vec::new();
        for b in 0..tok.len() / SEQ {
            for t in LAG..SEQ {
                rows.push(b * SEQ + t);
                labels.push(tok[b * SEQ + t - LAG]);
            }
        }
        (rows, labels)
    };
    for _ in 0..1500 {
        let tokens: Vec<usize> = (0..batch * SEQ)
            .map(|_| rng.random_range(0..VOCAB))
            .collect();
        let (rows, labels) = targets(&tokens);
        let grads = {
            let mut g = Graph::new();
            let logits = model.logits(&mut g, &tokens, batch);
            let flat = g.reshape(logits, [batch * SEQ, VOCAB]);
            let picked = g.index_rows(flat, &rows);
            let lp = heads::categorical_log_prob(&mut g, picked, &labels);
            let m = g.mean(lp);
            let l = g.neg(m);
            g.backward(l)
        };
        opt.step(&mut model, &grads);
    }
    let eval_batch = 100;
    let (mut correct, mut total) = (0, 0);
    for _ in 0..10 {
        let tokens: Vec<usize> = (0..eval_batch * SEQ)
            .map(|_| rng.random_range(0..VOCAB))
            .collect();
        let (rows, labels) = targets(&tokens);
        let mut g = Graph::inference();
        let logits = model.logits(&mut g, &tokens, eval_batch);
        let pred = heads::greedy(g.data(logits), VOCAB);
        for (r, l) in rows.iter().zip(&labels) {
            correct += (pred[*r] == *l) as usize;
            total += 1;
        }
    }
    correct as f64 / total as f64
}

#[test]
fn transformer_learns_the_copy_task() {
    let acc = copy_task(0);
    assert!(acc > 0.99, "copy-task accuracy {acc:.4} <= 0.99");
}
