//! Multi-head attention (self and cross) with causal and key-padding masks.

use autograd::{Float, Graph, Tensor, Var};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::init::Init;
use crate::linear::Linear;

/// Which positions a query may attend to.
#[derive(Clone, Copy, Debug, Default)]
pub struct AttentionMask<'m> {
    /// Query i sees keys j ≤ i only (needs Tq == Tk).
    pub causal: bool,
    /// `[B, Tk]` row-major, `true` = padding: that key is hidden from every query.
    pub key_padding: Option<&'m [bool]>,
}

impl<'m> AttentionMask<'m> {
    /// No masking: every query sees every key.
    pub fn none() -> Self {
        AttentionMask::default()
    }
    /// Causal masking only: query i sees keys 0..=i (needs Tq == Tk); no padding.
    pub fn causal() -> Self {
        AttentionMask {
            causal: true,
            key_padding: None,
        }
    }
    /// The additive mask (0 / −inf), `[Tq, Tk]` when only causal, `[B·H, Tq, Tk]` with padding;
    /// `None` when nothing is masked. A query whose keys are all hidden gets zero attention
    /// (the softmax returns zeros for an all −inf row).
    #[track_caller]
    pub fn additive<T: Float>(
        &self,
        batch: usize,
        heads: usize,
        tq: usize,
        tk: usize,
    ) -> Option<Tensor<T>> {
        if self.causal {
            assert_eq!(
                tq, tk,
                "causal attention needs as many queries as keys ({tq} vs {tk})"
            );
        }
        let hidden = |i: usize, j: usize| self.causal && j > i;
        match self.key_padding {
            None if !self.causal => None,
            None => Some(Tensor::from_fn([tq, tk], |k| {
                if hidden(k / tk, k % tk) {
                    T::NEG_INFINITY
                } else {
                    T::ZERO
                }
            })),
            Some(pad) => {
                assert_eq!(
                    pad.len(),
                    batch * tk,
                    "key_padding: {} entries for batch {batch} × {tk} keys",
                    pad.len()
                );
                Some(Tensor::from_fn([batch * heads, tq, tk], |k| {
                    let (bh, i, j) = (k / (tq * tk), (k / tk) % tq, k % tk);
                    let b = bh / heads;
                    if hidden(i, j) || pad[b * tk + j] {
                        T::NEG_INFINITY
                    } else {
                        T::ZERO
                    }
                }))
            }
        }
    }
}

/// softmax(Q Kᵀ/√dh + mask) V per head (dh = d_model / heads, the head width), with input and
/// output projections.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct MultiHeadAttention<T: Float = f32> {
    /// Query projection `d_model → d_model`, all heads side by side (head h owns columns
    /// h·dh..(h+1)·dh, dh = d_model / heads).
    pub q: Linear<T>,
    /// Key projection `d_model → d_model`, heads laid out as in `q`.
    pub k: Linear<T>,
    /// Value projection `d_model → d_model`, heads laid out as in `q`.
    pub v: Linear<T>,
    /// Output projection `d_model → d_model` of the heads' concatenated contexts.
    pub o: Linear<T>,
    /// Number of heads H; each head has width dh = d_model / H.
    pub heads: usize,
}
crate::impl_module!(MultiHeadAttention<T> { q, k, v, o });

impl<T: Float> MultiHeadAttention<T> {
    /// Four biased `d_model × d_model` projections drawn with `init`; panics unless `heads` is
    /// positive and divides `d_model`.
    #[track_caller]
    pub fn new(d_model: usize, heads: usize, init: Init, rng: &mut impl Rng) -> Self {
        assert!(
            heads > 0 && d_model.is_multiple_of(heads),
            "MultiHeadAttention: d_model {d_model} not divisible by {heads} heads"
        );
        let mut lin = || Linear::new(d_model, d_model, true, init, rng);
        MultiHeadAttention {
            q: lin(),
            k: lin(),
            v: lin(),
            o: lin(),
            heads,
        }
    }
    /// Self-attention, x: `[B, T, d]` -> `[B, T, d]`.
    pub fn forward<'a>(&'a self, g: &mut Graph<'a, T>, x: Var, mask: AttentionMask<'_>) -> Var {
        self.cross(g, x, x, mask)
    }
    /// Cross-attention: queries from `xq` `[B, Tq, d]`, keys/values from `xkv` `[B, Tk, d]`.
    #[track_caller]
    pub fn cross<'a>(
        &'a self,
        g: &mut Graph<'a, T>,
        xq: Var,
        xkv: Var,
        mask: AttentionMask<'_>,
    ) -> Var {
        let (sq, sk) = (g.shape(xq), g.shape(xkv));
        assert!(
            sq.rank() == 3 && sk.rank() == 3 && sq.dim(0) == sk.dim(0) && sq.dim(2) == sk.dim(2),
            "MultiHeadAttention: queries {sq} vs keys {sk}: need [B, Tq, d] and [B, Tk, d]"
        );
        let (b, tq, tk, d) = (sq.dim(0), sq.dim(1), sk.dim(1), sq.dim(2));
        let h = self.heads;
        let q = self.q.forward(g, xq);
        let k = self.k.forward(g, xkv);
        let v = self.v.forward(g, xkv);
        // one fused node reads the heads in place from the projections (autograd's
        // `attention`); `tests/gradcheck` checks it against the unfused composition
        let mask = mask.additive::<T>(b, h, tq, tk).map(|m| g.constant(m));
        let scale = T::from_f64(1.0 / ((d / h) as f64).sqrt());
        let ctx = g.attention(q, k, v, h, scale, mask);
        self.o.forward(g, ctx)
    }
}
