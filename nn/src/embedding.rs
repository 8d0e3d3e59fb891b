//! Embeddings, dropout and positional encodings.

use autograd::{Float, Graph, Param, Tensor, Var};
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use crate::init::Init;

/// A lookup table `[n, d]`: token ids -> rows.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct Embedding<T: Float = f32> {
    /// The table `[n, d]`: row i is the embedding of id i.
    pub table: Param<T>,
}
crate::impl_module!(Embedding<T> { table });

impl<T: Float> Embedding<T> {
    /// N(0, 1) entries, as PyTorch's `nn.Embedding`.
    pub fn new(n: usize, d: usize, rng: &mut impl Rng) -> Self {
        Embedding {
            table: Param::new(Init::Normal { std: 1.0 }.weight(&[n, d], rng)),
        }
    }
    /// ids (row-major, any leading shape `lead`) -> `[lead..., d]`
    #[track_caller]
    pub fn forward<'a>(&'a self, g: &mut Graph<'a, T>, ids: &[usize], lead: &[usize]) -> Var {
        let d = self.table.value.dims()[1];
        assert_eq!(
            lead.iter().product::<usize>(),
            ids.len(),
            "Embedding: {} ids do not fill shape {lead:?}",
            ids.len()
        );
        let t = g.param(&self.table);
        let rows = g.index_rows(t, ids);
        let mut shape = lead.to_vec();
        shape.push(d);
        g.reshape(rows, shape)
    }
}

/// Inverted dropout: in training, zero each element with probability `p` and scale the rest
/// by 1/(1 − p); in evaluation, the identity. The mask is sampled outside the tape and enters
/// as a constant (architecture.md §6).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Dropout {
    /// Probability of zeroing each element in training, in [0, 1).
    pub p: f64,
}

impl Dropout {
    /// Dropout with probability `p`; panics unless 0 ≤ p < 1.
    #[track_caller]
    pub fn new(p: f64) -> Self {
        assert!(
            (0.0..1.0).contains(&p),
            "Dropout: p must be in [0, 1), got {p}"
        );
        Dropout { p }
    }
    /// `rng: Some(..)` = training mode, `None` = evaluation (identity).
    pub fn forward<T: Float>(
        &self,
        g: &mut Graph<'_, T>,
        x: Var,
        rng: Option<&mut dyn rand::Rng>,
    ) -> Var {
        let Some(rng) = rng else { return x };
        if self.p == 0.0 {
            return x;
        }
        let keep = T::from_f64(1.0 / (1.0 - self.p));
        let mask = Tensor::from_fn(g.shape(x), |_| {
            if rng.random_bool(self.p) {
                T::ZERO
            } else {
                keep
            }
        });
        let m = g.constant(mask);
        g.mul(x, m)
    }
}

/// The sinusoidal table of "Attention is all you need": `[t, d]` with
/// PE[pos, 2i] = sin(pos / 10000^(2i/d)), PE[pos, 2i+1] = cos(pos / 10000^(2i/d)).
pub fn sinusoidal_positions<T: Float>(t: usize, d: usize) -> Tensor<T> {
    Tensor::from_fn([t, d], |k| {
        let (pos, j) = ((k / d) as f64, k % d);
        let freq = 10000f64.powf(-((j - j % 2) as f64) / d as f64);
        T::from_f64(if j % 2 == 0 {
            (pos * freq).sin()
        } else {
            (pos * freq).cos()
        })
    })
}

/// Learned positional embeddings `[max_len, d]`, N(0, 0.02) as GPT-style models initialise
/// them.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct LearnedPositions<T: Float = f32> {
    /// The table `[max_len, d]`: row t is added to the token at position t.
    pub table: Param<T>,
}
crate::impl_module!(LearnedPositions<T> { table });

impl<T: Float> LearnedPositions<T> {
    /// A table for sequences of up to `max_len` tokens of width `d`, entries N(0, 0.02) (std 0.02).
    pub fn new(max_len: usize, d: usize, rng: &mut impl Rng) -> Self {
        LearnedPositions {
            table: Param::new(Init::Normal { std: 0.02 }.weight(&[max_len, d], rng)),
        }
    }
    /// x: `[B, T, d]` -> x + PE[0..T] (broadcast over the batch)
    #[track_caller]
    pub fn forward<'a>(&'a self, g: &mut Graph<'a, T>, x: Var) -> Var {
        let s = g.shape(x);
        let max_len = self.table.value.dims()[0];
        assert!(
            s.rank() == 3 && s.dim(1) <= max_len,
            "LearnedPositions: input {s} longer than max_len {max_len}"
        );
        let table = g.param(&self.table);
        let pe = g.narrow(table, 0, 0, s.dim(1));
        g.add(x, pe)
    }
}
