//! Seeded initialisers. Weight layout is `[d_in, d_out]` (fan_in = d_in, fan_out = d_out);
//! for rank-3 ensemble weights `[N, d_in, d_out]` each member is initialised on its own.

use autograd::{Float, Tensor};
use faer::Mat;
use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// How a layer's initial weights and biases are drawn ([`Init::weight`], [`Init::bias`]),
/// following PyTorch's `nn.Linear` default and `torch.nn.init` schemes.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Init {
    /// PyTorch's `nn.Linear` default: weight Kaiming-uniform with a = √5, which is
    /// U(±1/√fan_in); bias U(±1/√fan_in). What the CleanRL-family reference code uses.
    TorchDefault,
    /// Kaiming (He) uniform with negative slope `a`: bound = √(2/(1+a²))·√(3/fan_in).
    KaimingUniform {
        /// Negative slope of the leaky ReLU the layer feeds (0 for a ReLU).
        a: f64,
    },
    /// U(lo, hi) for weights and biases alike.
    Uniform {
        /// Lower bound (inclusive).
        lo: f64,
        /// Upper bound (exclusive).
        hi: f64,
    },
    /// N(0, std²) for weights and biases alike.
    Normal {
        /// Standard deviation.
        std: f64,
    },
    /// Glorot: U(±√(6/(fan_in+fan_out))).
    XavierUniform,
    /// A (semi-)orthogonal matrix times `gain`: QR of a Gaussian matrix, column signs fixed
    /// by sign(diag R) so the result is uniformly (Haar) distributed.
    Orthogonal {
        /// Factor the orthonormal matrix is multiplied by.
        gain: f64,
    },
    /// Every weight and bias 0.
    Zeros,
    /// Every weight and bias the given value.
    Constant(f64),
}

/// Kaiming-uniform bound for fan_in and slope a (PyTorch `kaiming_uniform_`, leaky_relu gain).
pub fn kaiming_bound(fan_in: usize, a: f64) -> f64 {
    let gain = (2.0 / (1.0 + a * a)).sqrt();
    gain * (3.0 / fan_in.max(1) as f64).sqrt()
}

impl Init {
    /// A weight of `shape` (`[d_in, d_out]` or `[N, d_in, d_out]`).
    pub fn weight<T: Float>(&self, shape: &[usize], rng: &mut impl Rng) -> Tensor<T> {
        let (members, d_in, d_out) = match *shape {
            [i, o] => (1, i, o),
            [n, i, o] => (n, i, o),
            [o] => (1, 1, o),
            _ => panic!(
                "Init::weight: unsupported shape {shape:?} (need [d_in, d_out] or [N, d_in, d_out])"
            ),
        };
        let mut data = Vec::with_capacity(members * d_in * d_out);
        for _ in 0..members {
            data.extend(self.matrix(d_in, d_out, rng));
        }
        Tensor::from_vec(shape, data.into_iter().map(T::from_f64).collect())
    }
    /// A bias of `shape` (`[d_out]`, or `[N, 1, d_out]` for an ensemble) for a layer with
    /// `fan_in` inputs; `fan_in` sets the bound of the PyTorch-default and Kaiming schemes.
    pub fn bias<T: Float>(&self, fan_in: usize, shape: &[usize], rng: &mut impl Rng) -> Tensor<T> {
        let n: usize = shape.iter().product();
        let vals: Vec<f64> = match *self {
            // PyTorch: bias ~ U(±1/√fan_in) under the default and Kaiming schemes
            Init::TorchDefault | Init::KaimingUniform { .. } => {
                let b = 1.0 / (fan_in.max(1) as f64).sqrt();
                (0..n).map(|_| rng.random_range(-b..=b)).collect()
            }
            Init::Uniform { lo, hi } => (0..n).map(|_| rng.random_range(lo..hi)).collect(),
            Init::Normal { std } => (0..n).map(|_| std * normal(rng)).collect(),
            // Xavier and orthogonal schemes conventionally start biases at zero
            Init::XavierUniform | Init::Orthogonal { .. } | Init::Zeros => vec![0.0; n],
            Init::Constant(c) => vec![c; n],
        };
        Tensor::from_vec(shape, vals.into_iter().map(T::from_f64).collect())
    }

    fn matrix(&self, d_in: usize, d_out: usize, rng: &mut impl Rng) -> Vec<f64> {
        let n = d_in * d_out;
        let uniform =
            |b: f64, rng: &mut dyn FnMut() -> f64| (0..n).map(|_| b * rng()).collect::<Vec<f64>>();
        let mut u11 = || rng.random_range(-1.0..=1.0);
        match *self {
            Init::TorchDefault => uniform(kaiming_bound(d_in, 5f64.sqrt()), &mut u11),
            Init::KaimingUniform { a } => uniform(kaiming_bound(d_in, a), &mut u11),
            Init::XavierUniform => uniform((6.0 / (d_in + d_out).max(1) as f64).sqrt(), &mut u11),
            Init::Uniform { lo, hi } => (0..n).map(|_| rng.random_range(lo..hi)).collect(),
            Init::Normal { std } => (0..n).map(|_| std * normal(rng)).collect(),
            Init::Zeros => vec![0.0; n],
            Init::Constant(c) => vec![c; n],
            Init::Orthogonal { gain } => orthogonal(d_in, d_out, gain, rng),
        }
    }
}

fn normal(rng: &mut impl Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// Row-major `rows × cols` with orthonormal columns (rows ≥ cols) or rows (rows < cols).
fn orthogonal(rows: usize, cols: usize, gain: f64, rng: &mut impl Rng) -> Vec<f64> {
    let (tall_r, tall_c) = if rows >= cols {
        (rows, cols)
    } else {
        (cols, rows)
    };
    let a = Mat::<f64>::from_fn(tall_r, tall_c, |_, _| normal(rng));
    let qr = a.qr();
    let q = qr.compute_thin_Q();
    let r = qr.thin_R();
    let mut out = vec![0.0; rows * cols];
    for i in 0..tall_r {
        for j in 0..tall_c {
            let sign = if r[(j, j)] < 0.0 { -1.0 } else { 1.0 };
            let v = gain * q[(i, j)] * sign;
            if rows >= cols {
                out[i * cols + j] = v;
            } else {
                out[j * cols + i] = v;
            }
        }
    }
    out
}
