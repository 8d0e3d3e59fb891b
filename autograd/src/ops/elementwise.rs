//! Broadcasting binary ops, scalar (affine) ops and unary activations.

use crate::graph::{BinaryOp, Op, UnaryOp};
use crate::kernels::{broadcast, elementwise::map1};
use crate::shape::broadcast_shapes;
use crate::{Float, Graph, Tensor, Var, pool};

/// Numerically stable logistic function.
#[inline(always)]
pub(crate) fn sigmoid<T: Float>(x: T) -> T {
    if x >= T::ZERO {
        T::ONE / (T::ONE + (-x).exp())
    } else {
        let e = x.exp();
        e / (T::ONE + e)
    }
}

/// √(2/π), the GELU tanh-approximation constant.
pub(crate) const GELU_C: f64 = 0.797_884_560_802_865_4;
pub(crate) const GELU_K: f64 = 0.044_715;
/// 1/√2 and 1/√(2π), for the exact GELU.
pub(crate) const FRAC_1_SQRT_2: f64 = std::f64::consts::FRAC_1_SQRT_2;
pub(crate) const FRAC_1_SQRT_2PI: f64 = 0.398_942_280_401_432_7;

impl<'a, T: Float> Graph<'a, T> {
    #[track_caller]
    fn binary(&mut self, op: BinaryOp, a: Var, b: Var) -> Var {
        let (sa, sb) = (self.shape(a), self.shape(b));
        let so = broadcast_shapes(sa, sb).unwrap_or_else(|| {
            panic!(
                "{}: lhs {sa} vs rhs {sb}: shapes do not broadcast",
                op.name()
            )
        });
        let mut out = pool::take_for_overwrite(so.numel());
        let (da, db) = (self.data(a), self.data(b));
        macro_rules! fwd {
            ($f:expr) => {
                broadcast::binary_forward(
                    &mut out,
                    da,
                    sa,
                    db,
                    sb,
                    so,
                    #[inline(always)]
                    $f,
                )
            };
        }
        match op {
            BinaryOp::Add => fwd!(|x, y| x + y),
            BinaryOp::Sub => fwd!(|x, y| x - y),
            BinaryOp::Mul => fwd!(|x, y| x * y),
            BinaryOp::Div => fwd!(|x, y| x / y),
            BinaryOp::Minimum => fwd!(|x: T, y: T| x.minf(y)),
            BinaryOp::Maximum => fwd!(|x: T, y: T| x.maxf(y)),
        }
        self.push_op(Tensor::from_vec(so, out), Op::Binary(op, a, b), &[a, b])
    }

    /// `a + b`, NumPy broadcasting.
    #[track_caller]
    pub fn add(&mut self, a: Var, b: Var) -> Var {
        self.binary(BinaryOp::Add, a, b)
    }
    /// `a - b`, NumPy broadcasting.
    #[track_caller]
    pub fn sub(&mut self, a: Var, b: Var) -> Var {
        self.binary(BinaryOp::Sub, a, b)
    }
    /// `a * b` elementwise, NumPy broadcasting.
    #[track_caller]
    pub fn mul(&mut self, a: Var, b: Var) -> Var {
        self.binary(BinaryOp::Mul, a, b)
    }
    /// `a / b` elementwise, NumPy broadcasting.
    #[track_caller]
    pub fn div(&mut self, a: Var, b: Var) -> Var {
        self.binary(BinaryOp::Div, a, b)
    }
    /// Elementwise minimum; at ties the gradient is split equally (twin-critic `min(q1, q2)`).
    #[track_caller]
    pub fn minimum(&mut self, a: Var, b: Var) -> Var {
        self.binary(BinaryOp::Minimum, a, b)
    }
    /// Elementwise maximum; at ties the gradient is split equally.
    #[track_caller]
    pub fn maximum(&mut self, a: Var, b: Var) -> Var {
        self.binary(BinaryOp::Maximum, a, b)
    }

    /// `scale·x + shift`: the one op behind every scalar op.
    #[track_caller]
    pub fn affine(&mut self, x: Var, scale: T, shift: T) -> Var {
        let mut out = pool::take_for_overwrite(self.data(x).len());
        map1(&mut out, self.data(x), |v| scale * v + shift);
        let t = Tensor::from_vec(self.shape(x), out);
        self.push_op(t, Op::Affine { x, scale }, &[x])
    }
    /// `x + s`
    #[track_caller]
    pub fn add_scalar(&mut self, x: Var, s: T) -> Var {
        self.affine(x, T::ONE, s)
    }
    /// `x · s`
    #[track_caller]
    pub fn mul_scalar(&mut self, x: Var, s: T) -> Var {
        self.affine(x, s, T::ZERO)
    }
    /// `s - x`
    #[track_caller]
    pub fn rsub_scalar(&mut self, x: Var, s: T) -> Var {
        self.affine(x, -T::ONE, s)
    }
    /// `-x`
    #[track_caller]
    pub fn neg(&mut self, x: Var) -> Var {
        self.affine(x, -T::ONE, T::ZERO)
    }

    #[track_caller]
    fn unary(&mut self, op: UnaryOp<T>, x: Var) -> Var {
        let xs = self.data(x);
        let mut out = pool::take_for_overwrite(xs.len());
        // each closure inlined into the dispatched loop, so that it vectorises with it
        // (a heavy one such as GELU's is otherwise called once per element)
        macro_rules! fwd {
            ($f:expr) => {
                map1(
                    &mut out,
                    xs,
                    #[inline(always)]
                    $f,
                )
            };
        }
        match op {
            UnaryOp::Exp => fwd!(|v| v.exp()),
            UnaryOp::Log => fwd!(|v| v.ln()),
            UnaryOp::Sqrt => fwd!(|v| v.sqrt()),
            UnaryOp::Abs => fwd!(|v| v.abs()),
            UnaryOp::Square => fwd!(|v| v * v),
            UnaryOp::Tanh => fwd!(|v| v.tanh()),
            UnaryOp::Sigmoid => fwd!(|v| sigmoid(v)),
            UnaryOp::Relu => fwd!(|v| if v > T::ZERO { v } else { T::ZERO }),
            UnaryOp::LeakyRelu(slope) => {
                fwd!(|v| if v > T::ZERO { v } else { slope * v })
            }
            UnaryOp::Elu(alpha) => fwd!(|v| {
                if v > T::ZERO {
                    v
                } else {
                    alpha * (v.exp() - T::ONE)
                }
            }),
            // log(1 + e^x) = max(x, 0) + log1p(e^{-|x|}): no overflow for large |x|
            UnaryOp::Softplus => fwd!(|v| v.maxf(T::ZERO) + (-v.abs()).exp().ln_1p()),
            UnaryOp::GeluTanh => {
                let (c, k) = (T::from_f64(GELU_C), T::from_f64(GELU_K));
                fwd!(|v| { T::HALF * v * (T::ONE + (c * (v + k * v * v * v)).tanh_kernel()) })
            }
            UnaryOp::GeluErf => {
                let r = T::from_f64(FRAC_1_SQRT_2);
                fwd!(|v| T::HALF * v * (T::ONE + (v * r).erf()))
            }
            UnaryOp::Clamp(lo, hi) => fwd!(|v| v.maxf(lo).minf(hi)),
            UnaryOp::Powf(p) => fwd!(|v| v.powf(p)),
        }
        let t = Tensor::from_vec(self.shape(x), out);
        self.push_op(t, Op::Unary(op, x), &[x])
    }

    /// `e^x`
    #[track_caller]
    pub fn exp(&mut self, x: Var) -> Var {
        self.unary(UnaryOp::Exp, x)
    }
    /// natural log
    #[track_caller]
    pub fn log(&mut self, x: Var) -> Var {
        self.unary(UnaryOp::Log, x)
    }
    /// √x; the gradient 1/(2√x) is infinite at 0.
    #[track_caller]
    pub fn sqrt(&mut self, x: Var) -> Var {
        self.unary(UnaryOp::Sqrt, x)
    }
    /// |x|; subgradient 0 at 0.
    #[track_caller]
    pub fn abs(&mut self, x: Var) -> Var {
        self.unary(UnaryOp::Abs, x)
    }
    /// x².
    #[track_caller]
    pub fn square(&mut self, x: Var) -> Var {
        self.unary(UnaryOp::Square, x)
    }
    /// tanh x, from `libm`; gradient 1 − tanh² x.
    #[track_caller]
    pub fn tanh(&mut self, x: Var) -> Var {
        self.unary(UnaryOp::Tanh, x)
    }
    /// The logistic function 1/(1 + e^−x), in a form that overflows for neither sign of x.
    #[track_caller]
    pub fn sigmoid(&mut self, x: Var) -> Var {
        self.unary(UnaryOp::Sigmoid, x)
    }
    /// max(x, 0); subgradient 0 at 0 (as PyTorch).
    #[track_caller]
    pub fn relu(&mut self, x: Var) -> Var {
        self.unary(UnaryOp::Relu, x)
    }
    /// x for x > 0, `slope·x` otherwise.
    #[track_caller]
    pub fn leaky_relu(&mut self, x: Var, slope: T) -> Var {
        self.unary(UnaryOp::LeakyRelu(slope), x)
    }
    /// x for x > 0, `alpha·(e^x − 1)` otherwise.
    #[track_caller]
    pub fn elu(&mut self, x: Var, alpha: T) -> Var {
        self.unary(UnaryOp::Elu(alpha), x)
    }
    /// log(1 + e^x), computed stably.
    #[track_caller]
    pub fn softplus(&mut self, x: Var) -> Var {
        self.unary(UnaryOp::Softplus, x)
    }
    /// GELU, tanh approximation (PyTorch's `approximate="tanh"`).
    #[track_caller]
    pub fn gelu(&mut self, x: Var) -> Var {
        self.unary(UnaryOp::GeluTanh, x)
    }
    /// GELU, exact: x·Φ(x) with erf.
    #[track_caller]
    pub fn gelu_erf(&mut self, x: Var) -> Var {
        self.unary(UnaryOp::GeluErf, x)
    }
    /// Clamps into [lo, hi]; gradient 1 inside (bounds included, as PyTorch), 0 outside.
    #[track_caller]
    pub fn clamp(&mut self, x: Var, lo: T, hi: T) -> Var {
        assert!(lo <= hi, "clamp: lo {lo} > hi {hi}");
        self.unary(UnaryOp::Clamp(lo, hi), x)
    }
    /// `x^p` for a constant p (negative x needs an integer p).
    #[track_caller]
    pub fn powf(&mut self, x: Var, p: T) -> Var {
        self.unary(UnaryOp::Powf(p), x)
    }
    /// `x^n` for an integer constant n.
    #[track_caller]
    pub fn powi(&mut self, x: Var, n: i32) -> Var {
        self.unary(UnaryOp::Powf(T::from_f64(n as f64)), x)
    }
    /// Materialises `x` broadcast to `shape` (rarely needed: the binary ops broadcast).
    #[track_caller]
    pub fn broadcast_to(&mut self, x: Var, shape: impl Into<crate::Shape>) -> Var {
        let shape = shape.into();
        let sx = self.shape(x);
        match broadcast_shapes(sx, shape) {
            Some(s) if s == shape => {}
            _ => panic!("broadcast_to: {sx} cannot broadcast to {shape}"),
        }
        let zeros = self.constant(Tensor::zeros(shape));
        self.add(x, zeros)
    }
}
