//! Reverse sweep. All derivatives of the crate live in the one `match` below, each arm with
//! its derivative as a comment. Gradient buffers come from the pool; the first contribution
//! to a slot overwrites ("fresh"), later ones add, so there is no zero-fill and fan-out
//! accumulates by construction.

use crate::graph::{
    BinaryOp, LeafKind, Node, Op, ReduceOp, UnaryOp, aux_slice, value_data, value_shape,
};
use crate::kernels::attention::{
    AttentionDims, KeySpans, row_dots, softmax_rows_backward, weighted_rows,
    weighted_rows_transposed,
};
use crate::kernels::axis::for_each_lane;
use crate::kernels::broadcast::{Side, binary_backward};
use crate::kernels::dispatch;
use crate::kernels::elementwise::{acc1, acc2, acc3};
use crate::kernels::matmul::{MatOperand, MatmulPlan, gemm};
use crate::ops::matmul::for_each_member;
use crate::ops_support::{FRAC_1_SQRT_2, FRAC_1_SQRT_2PI, GELU_C, GELU_K, sigmoid};
use crate::ops_support::{LayerNormBackward, invert_perm, permute_copy};
use crate::{Float, Grads, Graph, Shape, Tensor, Var, pool};

/// Per-node gradient slots for one sweep.
struct GradStore<T: Float> {
    slots: Vec<Option<Tensor<T>>>,
}

impl<T: Float> GradStore<T> {
    /// The gradient buffer of node `i` and whether it is fresh (stale contents: overwrite).
    fn slot(&mut self, i: Var, shape: Shape) -> (&mut [T], bool) {
        let s = &mut self.slots[i.0 as usize];
        let fresh = s.is_none();
        if fresh {
            *s = Some(Tensor::from_vec(
                shape,
                pool::take_for_overwrite(shape.numel()),
            ));
        }
        (s.as_mut().unwrap().data_mut(), fresh)
    }
    /// Like `slot`, but a fresh buffer is zeroed (for scatter-style contributions).
    fn slot_zeroed(&mut self, i: Var, shape: Shape) -> &mut [T] {
        let (d, fresh) = self.slot(i, shape);
        if fresh {
            d.fill(T::ZERO);
        }
        d
    }
    /// Hands over a whole gradient: moved in if the slot is empty, added otherwise.
    fn give(&mut self, i: Var, g: Tensor<T>) {
        match &mut self.slots[i.0 as usize] {
            s @ None => *s = Some(g),
            Some(acc) => acc
                .data_mut()
                .iter_mut()
                .zip(g.data())
                .for_each(|(a, &b)| *a += b),
        }
    }
}

impl<'a, T: Float> Graph<'a, T> {
    /// Reverse-mode sweep from a one-element `loss`; consumes the graph, so every borrow of
    /// parameters ends here and the optimiser may take `&mut model` right after.
    #[track_caller]
    pub fn backward(self, loss: Var) -> Grads<T> {
        assert!(
            self.is_recording(),
            "backward: called on an inference graph (Graph::inference() records no tape)"
        );
        let sl = self.shape(loss);
        assert!(
            sl.numel() == 1,
            "backward: loss must have exactly one element, got shape {sl}"
        );
        let n = loss.index() + 1;
        let nodes = &self.nodes;
        let aux = &self.aux;
        let mut store = GradStore {
            slots: (0..n).map(|_| None).collect(),
        };
        if nodes[loss.index()].requires_grad {
            store.slots[loss.index()] = Some(Tensor::full(sl, T::ONE));
        }
        for i in (0..n).rev() {
            let node = &nodes[i];
            if !node.requires_grad || matches!(node.op, Op::Leaf(_)) {
                continue;
            }
            let Some(dy) = store.slots[i].take() else {
                continue;
            };
            if let Op::Reshape(x) = node.op {
                // same elements, new shape: dy moves to x under x's shape, no copy
                let sx = value_shape(&nodes[x.index()]);
                store.give(x, dy.reshape(sx));
                continue;
            }
            if let Op::Binary(BinaryOp::Add, a, b) = node.op
                && a != b
                && value_shape(&nodes[a.index()]) == dy.shape()
                && value_shape(&nodes[b.index()]) == dy.shape()
            {
                // a + b without broadcasting (residual connections): both sides receive dy
                // itself, so the buffer moves to one side and only the other gets a copy
                if nodes[b.index()].requires_grad {
                    let (dst, fresh) = store.slot(b, dy.shape());
                    acc1(dst, fresh, dy.data(), |v| v);
                }
                if nodes[a.index()].requires_grad {
                    store.give(a, dy);
                }
                continue;
            }
            backward_node(nodes, aux, i, node, &dy, &mut store);
            // `dy` drops here and its buffer returns to the pool.
        }
        let mut grads = Grads::default();
        for (i, node) in nodes.iter().enumerate().take(n) {
            if let Op::Leaf(kind) = node.op
                && node.requires_grad
                && let Some(g) = store.slots[i].take()
            {
                match kind {
                    LeafKind::Param(id) => grads.insert_param(id, g),
                    LeafKind::Input => grads.insert_input(Var(i as u32), g),
                    LeafKind::Constant => {}
                }
            }
        }
        grads
    }
}

#[inline(always)]
fn sign<T: Float>(x: T) -> T {
    if x > T::ZERO {
        T::ONE
    } else if x < T::ZERO {
        -T::ONE
    } else {
        T::ZERO
    }
}

fn backward_node<T: Float>(
    nodes: &[Node<'_, T>],
    aux: &[u32],
    i: usize,
    node: &Node<'_, T>,
    dy: &Tensor<T>,
    store: &mut GradStore<T>,
) {
    let data = |v: Var| value_data(nodes, v.index());
    let shape = |v: Var| value_shape(&nodes[v.index()]);
    let need = |v: Var| nodes[v.index()].requires_grad;
    let g = dy.data();
    let y = value_data(nodes, i);
    let sy = value_shape(node);

    match node.op {
        Op::Leaf(_) | Op::Detach => {}

        // handled in the sweep, which owns dy and can move it
        Op::Reshape(_) => unreachable!("reshape is handled before backward_node"),

        Op::Binary(op, a, b) => {
            let (sa, sb) = (shape(a), shape(b));
            let (ad, bd) = (data(a), data(b));
            let half = T::HALF;
            for (side, v, sv) in [(Side::Lhs, a, sa), (Side::Rhs, b, sb)] {
                if !need(v) {
                    continue;
                }
                let (dst, fresh) = store.slot(v, sv);
                macro_rules! bw {
                    ($f:expr) => {
                        binary_backward(
                            dst,
                            fresh,
                            side,
                            g,
                            ad,
                            sa,
                            bd,
                            sb,
                            sy,
                            #[inline(always)]
                            $f,
                        )
                    };
                }
                match (op, side) {
                    // d(a+b)/da = 1, d(a+b)/db = 1
                    (BinaryOp::Add, _) => bw!(|g, _, _| g),
                    // d(a−b)/da = 1, d(a−b)/db = −1
                    (BinaryOp::Sub, Side::Lhs) => bw!(|g, _, _| g),
                    (BinaryOp::Sub, Side::Rhs) => bw!(|g: T, _, _| -g),
                    // d(ab)/da = b, d(ab)/db = a
                    (BinaryOp::Mul, Side::Lhs) => bw!(|g, _, b| g * b),
                    (BinaryOp::Mul, Side::Rhs) => bw!(|g, a, _| g * a),
                    // d(a/b)/da = 1/b, d(a/b)/db = −a/b²
                    (BinaryOp::Div, Side::Lhs) => bw!(|g, _, b| g / b),
                    (BinaryOp::Div, Side::Rhs) => bw!(|g: T, a, b| -g * a / (b * b)),
                    // min/max: 1 to the selected side, ½ to each at a tie
                    (BinaryOp::Minimum, Side::Lhs) => bw!(|g, a: T, b: T| {
                        if a < b {
                            g
                        } else if a == b {
                            g * half
                        } else {
                            T::ZERO
                        }
                    }),
                    (BinaryOp::Minimum, Side::Rhs) => bw!(|g, a: T, b: T| {
                        if b < a {
                            g
                        } else if a == b {
                            g * half
                        } else {
                            T::ZERO
                        }
                    }),
                    (BinaryOp::Maximum, Side::Lhs) => bw!(|g, a: T, b: T| {
                        if a > b {
                            g
                        } else if a == b {
                            g * half
                        } else {
                            T::ZERO
                        }
                    }),
                    (BinaryOp::Maximum, Side::Rhs) => bw!(|g, a: T, b: T| {
                        if b > a {
                            g
                        } else if a == b {
                            g * half
                        } else {
                            T::ZERO
                        }
                    }),
                }
            }
        }

        Op::Affine { x, scale } => {
            // d(scale·x + shift)/dx = scale
            let (dst, fresh) = store.slot(x, shape(x));
            acc1(dst, fresh, g, |g| g * scale);
        }

        Op::Unary(op, x) => {
            let xd = data(x);
            let (dst, fresh) = store.slot(x, shape(x));
            macro_rules! bw {
                ($f:expr) => {
                    // inlined into the dispatched loop (GELU's would be a call per element)
                    acc3(
                        dst,
                        fresh,
                        g,
                        xd,
                        y,
                        #[inline(always)]
                        $f,
                    )
                };
            }
            match op {
                // d e^x = e^x = y
                UnaryOp::Exp => bw!(|g, _, y| g * y),
                // d ln x = 1/x
                UnaryOp::Log => bw!(|g, x, _| g / x),
                // d √x = 1/(2√x) = 1/(2y)
                UnaryOp::Sqrt => bw!(|g, _, y| g * T::HALF / y),
                // d|x| = sign(x) (0 at 0)
                UnaryOp::Abs => bw!(|g, x, _| g * sign(x)),
                // d x² = 2x
                UnaryOp::Square => bw!(|g, x, _| g * T::TWO * x),
                // d tanh = 1 − y²
                UnaryOp::Tanh => bw!(|g, _, y| g * (T::ONE - y * y)),
                // d σ = σ(x)σ(−x): 1 − y would cancel for x ≫ 0 (y rounds to 1 − a few ulps)
                UnaryOp::Sigmoid => bw!(|g, x: T, y| g * y * sigmoid(-x)),
                // d relu = [x > 0]
                UnaryOp::Relu => bw!(|g, x, _| if x > T::ZERO { g } else { T::ZERO }),
                // d leaky = 1 for x > 0, slope otherwise
                UnaryOp::LeakyRelu(s) => bw!(|g, x, _| if x > T::ZERO { g } else { g * s }),
                // d elu = 1 for x > 0, α e^x = y + α otherwise
                UnaryOp::Elu(al) => bw!(|g, x, y| if x > T::ZERO { g } else { g * (y + al) }),
                // d log(1 + e^x) = σ(x)
                UnaryOp::Softplus => bw!(|g, x, _| g * sigmoid(x)),
                // y = ½x(1 + tanh u), u = c(x + kx³):
                // dy/dx = ½(1 + tanh u) + ½x(1 − tanh² u)·c(1 + 3kx²)
                UnaryOp::GeluTanh => {
                    let (c, k) = (T::from_f64(GELU_C), T::from_f64(GELU_K));
                    let three = T::from_f64(3.0);
                    bw!(|g, x, _| {
                        let t = (c * (x + k * x * x * x)).tanh_kernel();
                        g * (T::HALF * (T::ONE + t)
                            + T::HALF * x * (T::ONE - t * t) * c * (T::ONE + three * k * x * x))
                    })
                }
                // y = xΦ(x): dy/dx = Φ(x) + xφ(x)
                UnaryOp::GeluErf => {
                    let (r, s) = (T::from_f64(FRAC_1_SQRT_2), T::from_f64(FRAC_1_SQRT_2PI));
                    bw!(|g, x, _| {
                        let cdf = T::HALF * (T::ONE + (x * r).erf());
                        let pdf = s * (-T::HALF * x * x).exp();
                        g * (cdf + x * pdf)
                    })
                }
                // d clamp = 1 inside [lo, hi], 0 outside
                UnaryOp::Clamp(lo, hi) => {
                    bw!(|g, x, _| if x >= lo && x <= hi { g } else { T::ZERO })
                }
                // d x^p = p·x^(p−1)
                UnaryOp::Powf(p) => bw!(|g, x, _| g * p * x.powf(p - T::ONE)),
            }
        }

        Op::Reduce { x, kind, axis } => {
            let sx = shape(x);
            let (outer, len, inner) = match axis {
                None => (1, sx.numel(), 1),
                Some(a) => sx.split_at_axis(a as usize),
            };
            let xd = data(x);
            match kind {
                // d Σ/dx_l = 1; d mean/dx_l = 1/len: dy broadcast back along the axis
                ReduceOp::Sum | ReduceOp::Mean => {
                    let scale = if kind == ReduceOp::Mean {
                        T::ONE / T::from_usize(len)
                    } else {
                        T::ONE
                    };
                    let (dst, fresh) = store.slot(x, sx);
                    for o in 0..outer {
                        let src = &g[o * inner..(o + 1) * inner];
                        for l in 0..len {
                            let d0 = (o * len + l) * inner;
                            acc1(&mut dst[d0..d0 + inner], fresh, src, |v| v * scale);
                        }
                    }
                }
                // d max/dx_l = 1 at the first maximal element of the lane, 0 elsewhere
                ReduceOp::Max | ReduceOp::Min => {
                    let dst = store.slot_zeroed(x, sx);
                    for_each_lane(outer, len, inner, |lane, base| {
                        if let Some(l) = (0..len).find(|&l| xd[base + l * inner] == y[lane]) {
                            dst[base + l * inner] += g[lane];
                        }
                    });
                }
            }
        }

        Op::Softmax { x, axis } | Op::LogSoftmax { x, axis } | Op::LogSumExp { x, axis } => {
            let sx = shape(x);
            let (outer, len, inner) = sx.split_at_axis(axis as usize);
            let xd = data(x);
            let (dst, fresh) = store.slot(x, sx);
            let put = |dst: &mut [T], k: usize, v: T| {
                if fresh { dst[k] = v } else { dst[k] += v }
            };
            for_each_lane(outer, len, inner, |lane, base| {
                let at = |l: usize| base + l * inner;
                match node.op {
                    // dx = y ⊙ (dy − Σ dy·y)
                    Op::Softmax { .. } => {
                        let s = (0..len).fold(T::ZERO, |s, l| s + g[at(l)] * y[at(l)]);
                        (0..len).for_each(|l| put(dst, at(l), y[at(l)] * (g[at(l)] - s)));
                    }
                    // dx = dy − softmax ⊙ Σ dy, softmax = e^y
                    Op::LogSoftmax { .. } => {
                        let s = (0..len).fold(T::ZERO, |s, l| s + g[at(l)]);
                        (0..len).for_each(|l| put(dst, at(l), g[at(l)] - y[at(l)].exp() * s));
                    }
                    // dx_l = dy · e^{x_l − y} (softmax); a fully −inf lane gets 0
                    _ => {
                        let lse = y[lane];
                        (0..len).for_each(|l| {
                            let w = if lse == T::NEG_INFINITY {
                                T::ZERO
                            } else {
                                (xd[at(l)] - lse).exp()
                            };
                            put(dst, at(l), g[lane] * w)
                        });
                    }
                }
            });
        }

        Op::MatMul { a, b, ta, tb } => {
            // C = op(A)·op(B): dop(A) = dC·op(B)ᵀ, dop(B) = op(A)ᵀ·dC; transposes are views
            let (sa, sb) = (shape(a), shape(b));
            let p = MatmulPlan::new("matmul", sa, sb, ta, tb);
            let (m, k, n) = (p.m, p.k, p.n);
            let (ad, bd) = (data(a), data(b));
            let a_dims = if ta { (k, m) } else { (m, k) };
            let b_dims = if tb { (n, k) } else { (k, n) };
            if need(a) {
                let (dst, fresh) = store.slot(a, sa);
                if fresh && p.batch == 0 {
                    dst.fill(T::ZERO);
                }
                for bi in 0..p.batch {
                    let (ao, bo, co) = p.offsets(bi);
                    let accumulate = !fresh || (!p.a_batched && bi > 0);
                    let da = &mut dst[ao..ao + m * k];
                    let bm = opnd(&bd[bo..bo + k * n], b_dims, tb);
                    let dc = &g[co..co + m * n];
                    if !ta {
                        // dA = dC·op(B)ᵀ
                        let bt = MatOperand {
                            transposed: !tb,
                            ..bm
                        };
                        gemm(da, accumulate, opnd(dc, (m, n), false), bt, T::ONE);
                    } else {
                        // A stored as Aᵀ: d(Aᵀ)… = (dC·op(B)ᵀ)ᵀ = op(B)·dCᵀ
                        gemm(da, accumulate, bm, opnd(dc, (m, n), true), T::ONE);
                    }
                }
            }
            if need(b) {
                let (dst, fresh) = store.slot(b, sb);
                if fresh && p.batch == 0 {
                    dst.fill(T::ZERO);
                }
                for bi in 0..p.batch {
                    let (ao, bo, co) = p.offsets(bi);
                    let accumulate = !fresh || (!p.b_batched && bi > 0);
                    let db = &mut dst[bo..bo + k * n];
                    let am = opnd(&ad[ao..ao + m * k], a_dims, ta);
                    let dc = &g[co..co + m * n];
                    if !tb {
                        // dB = op(A)ᵀ·dC
                        let at = MatOperand {
                            transposed: !ta,
                            ..am
                        };
                        gemm(db, accumulate, at, opnd(dc, (m, n), false), T::ONE);
                    } else {
                        // B stored as Bᵀ: (op(A)ᵀ·dC)ᵀ = dCᵀ·op(A)
                        gemm(db, accumulate, opnd(dc, (m, n), true), am, T::ONE);
                    }
                }
            }
        }

        Op::Linear { x, w, b } => {
            // Y = X·W + b: dX = dY·Wᵀ, dW = Xᵀ·dY, db = Σ_rows dY
            let (sx, sw) = (shape(x), shape(w));
            let (d_in, d_out) = (sw.dim(0), sw.dim(1));
            let rows = sx.numel() / d_in.max(1);
            let concat_parts = match nodes[x.index()].op {
                Op::Concat { inputs, axis } if axis as usize + 1 == sx.rank() => {
                    Some(aux_slice(aux, inputs))
                }
                _ => None,
            };
            // dX (or a part's dXₚ) = dY·Wᵀ over the rows of W that multiply it
            let mut input_grad = |target: Var, first_row: usize, width: usize| {
                let (dst, fresh) = store.slot(target, shape(target));
                let w_rows = &data(w)[first_row * d_out..(first_row + width) * d_out];
                let w_rows_t = MatOperand::new(w_rows, width, d_out, true);
                gemm(
                    dst,
                    !fresh,
                    MatOperand::new(g, rows, d_out, false),
                    w_rows_t,
                    T::ONE,
                );
            };
            match concat_parts {
                // x = [x₁ | x₂ | …] along its last axis and some part takes no gradient (a
                // critic's observation next to its action): each part that needs one gets
                // dY·Wₚᵀ straight into its slot, and the others no product at all
                Some(parts) if parts.iter().any(|&p| !need(Var(p))) => {
                    let mut first_row = 0;
                    for &p in parts {
                        let width = shape(Var(p)).last();
                        if need(Var(p)) {
                            input_grad(Var(p), first_row, width);
                        }
                        first_row += width;
                    }
                }
                _ if need(x) => input_grad(x, 0, d_in),
                _ => {}
            }
            if need(w) {
                let (dst, fresh) = store.slot(w, sw);
                let xt = MatOperand::new(data(x), rows, d_in, true);
                gemm(
                    dst,
                    !fresh,
                    xt,
                    MatOperand::new(g, rows, d_out, false),
                    T::ONE,
                );
            }
            if let Some(b) = b
                && need(b)
            {
                let dst = store.slot_zeroed(b, shape(b));
                for row in g.chunks_exact(d_out.max(1)) {
                    acc1(dst, false, row, |v| v);
                }
            }
        }

        Op::EnsembleLinear { x, w, b } => {
            // Y_i = X_i·W_i + b_i: dX_i = dY_i·W_iᵀ (summed over i for a shared X),
            // dW_i = X_iᵀ·dY_i, db_i = Σ_rows dY_i; every member's products apart (on the
            // rayon pool when large), a shared X's sum in member order
            let (sx, sw) = (shape(x), shape(w));
            let (members, d_in, d_out) = (sw.dim(0), sw.dim(1), sw.dim(2));
            let shared = sx.rank() == 2;
            let rows = if shared { sx.dim(0) } else { sx.dim(1) };
            let work = rows * d_in * d_out;
            let (xd, wd) = (data(x), data(w));
            let dy = |i: usize| &g[i * rows * d_out..(i + 1) * rows * d_out];
            let w_of = |i: usize| &wd[i * d_in * d_out..(i + 1) * d_in * d_out];
            let x_of = |i: usize| {
                if shared {
                    xd
                } else {
                    &xd[i * rows * d_in..(i + 1) * rows * d_in]
                }
            };
            // dX_i = dY_i·W_iᵀ into `dst` (accumulating or not)
            let dx = |i: usize, dst: &mut [T], accumulate: bool| {
                gemm(
                    dst,
                    accumulate,
                    MatOperand::new(dy(i), rows, d_out, false),
                    MatOperand::new(w_of(i), d_in, d_out, true),
                    T::ONE,
                )
            };
            if need(x) {
                let (dst, fresh) = store.slot(x, sx);
                if shared {
                    for i in 0..members {
                        dx(i, dst, !fresh || i > 0);
                    }
                } else {
                    for_each_member(dst, rows * d_in, work, |i, d| dx(i, d, !fresh));
                }
            }
            if need(w) {
                let (dst, fresh) = store.slot(w, sw);
                for_each_member(dst, d_in * d_out, work, |i, d| {
                    gemm(
                        d,
                        !fresh,
                        MatOperand::new(x_of(i), rows, d_in, true),
                        MatOperand::new(dy(i), rows, d_out, false),
                        T::ONE,
                    )
                });
            }
            if let Some(b) = b
                && need(b)
            {
                let dst = store.slot_zeroed(b, shape(b));
                for i in 0..members {
                    let db = &mut dst[i * d_out..(i + 1) * d_out];
                    for row in dy(i).chunks_exact(d_out.max(1)) {
                        acc1(db, false, row, |v| v);
                    }
                }
            }
        }

        Op::Permute { x, perm } => {
            // a permutation's adjoint is the inverse permutation
            let (dst, fresh) = store.slot(x, shape(x));
            permute_copy(g, sy, invert_perm(perm), dst, !fresh);
        }

        Op::Concat { inputs, axis } => {
            // each input receives its own block of dy
            let (outer, total, inner) = sy.split_at_axis(axis as usize);
            let mut offset = 0;
            for &vi in aux_slice(aux, inputs) {
                let v = Var(vi);
                let sv = shape(v);
                let len = sv.dim(axis as usize);
                if need(v) {
                    let (dst, fresh) = store.slot(v, sv);
                    for o in 0..outer {
                        let s0 = (o * total + offset) * inner;
                        let d = &mut dst[o * len * inner..(o + 1) * len * inner];
                        acc1(d, fresh, &g[s0..s0 + len * inner], |v| v);
                    }
                }
                offset += len;
            }
        }

        Op::Narrow { x, axis, start } => {
            // dy lands in the window, zeros elsewhere
            let sx = shape(x);
            let (outer, full, inner) = sx.split_at_axis(axis as usize);
            let len = sy.dim(axis as usize);
            let dst = store.slot_zeroed(x, sx);
            for o in 0..outer {
                let d0 = (o * full + start as usize) * inner;
                let src = &g[o * len * inner..(o + 1) * len * inner];
                acc1(&mut dst[d0..d0 + len * inner], false, src, |v| v);
            }
        }

        Op::Gather { x, axis, idx } => {
            // scatter-add: dx[o, idx[o,j,i], i] += dy[o, j, i]
            let sx = shape(x);
            let (outer, len, inner) = sx.split_at_axis(axis as usize);
            let m = sy.dim(axis as usize);
            let idx = aux_slice(aux, idx);
            let dst = store.slot_zeroed(x, sx);
            for o in 0..outer {
                for j in 0..m {
                    for ii in 0..inner {
                        let k = (o * m + j) * inner + ii;
                        dst[(o * len + idx[k] as usize) * inner + ii] += g[k];
                    }
                }
            }
        }

        Op::IndexSelect { x, axis, idx } => {
            // scatter-add of whole slices: dx[o, idx[j], :] += dy[o, j, :]
            let sx = shape(x);
            let (outer, len, inner) = sx.split_at_axis(axis as usize);
            let idx = aux_slice(aux, idx);
            let m = idx.len();
            let dst = store.slot_zeroed(x, sx);
            for o in 0..outer {
                for (j, &r) in idx.iter().enumerate() {
                    let d0 = (o * len + r as usize) * inner;
                    let s0 = (o * m + j) * inner;
                    acc1(&mut dst[d0..d0 + inner], false, &g[s0..s0 + inner], |v| v);
                }
            }
        }

        Op::Where { mask, a, b } => {
            // d/da = [mask], d/db = [!mask]
            let mask = aux_slice(aux, mask);
            for (v, keep) in [(a, 1u32), (b, 0u32)] {
                if need(v) {
                    let (dst, fresh) = store.slot(v, shape(v));
                    masked_acc(dst, fresh, g, mask, keep);
                }
            }
        }

        Op::MaskedFill { x, mask } => {
            // filled positions are constants: d/dx = [!mask]
            let mask = aux_slice(aux, mask);
            let (dst, fresh) = store.slot(x, shape(x));
            masked_acc(dst, fresh, g, mask, 0);
        }

        Op::Mse { pred, target } => {
            // L = (1/N) Σ (p − t)²: dL/dp = 2(p − t)/N, dL/dt = −2(p − t)/N
            let (pd, td) = (data(pred), data(target));
            let scale = T::TWO * g[0] / T::from_usize(pd.len().max(1));
            if need(pred) {
                let (dst, fresh) = store.slot(pred, shape(pred));
                acc2(dst, fresh, pd, td, |p, t| scale * (p - t));
            }
            if need(target) {
                let (dst, fresh) = store.slot(target, shape(target));
                acc2(dst, fresh, pd, td, |p, t| scale * (t - p));
            }
        }

        Op::LayerNorm {
            x,
            gamma,
            beta,
            eps,
        } => {
            // x̂ = (x − μ)·r, r = 1/√(σ² + eps), y = x̂γ + β:
            // dβ = Σ_rows dy, dγ = Σ_rows dy·x̂,
            // dx = r·(dx̂ − mean(dx̂) − x̂·mean(dx̂·x̂)) with dx̂ = dy·γ
            let sx = shape(x);
            let d = sx.last().max(1);
            let mut dgamma = need(gamma).then(|| Tensor::<T>::zeros([d]));
            let mut dx = need(x).then(|| store.slot(x, sx));
            dispatch(LayerNormBackward {
                x: data(x),
                gamma: data(gamma),
                dy: g,
                eps,
                dgamma: dgamma.as_mut().map(|t| t.data_mut()),
                dx: dx.as_mut().map(|(dst, fresh)| (&mut **dst, *fresh)),
            });
            if let Some(dg) = dgamma {
                store.give(gamma, dg);
            }
            if need(beta) {
                let dst = store.slot_zeroed(beta, shape(beta));
                for gr in g.chunks_exact(d) {
                    acc1(dst, false, gr, |v| v);
                }
            }
        }

        Op::Huber {
            pred,
            target,
            delta,
        } => {
            // dL/dp = clip(p − t, −δ, δ)/N, dL/dt = −dL/dp
            let (pd, td) = (data(pred), data(target));
            let scale = g[0] / T::from_usize(pd.len().max(1));
            let clip = move |d: T| d.maxf(-delta).minf(delta);
            if need(pred) {
                let (dst, fresh) = store.slot(pred, shape(pred));
                acc2(dst, fresh, pd, td, |p, t| scale * clip(p - t));
            }
            if need(target) {
                let (dst, fresh) = store.slot(target, shape(target));
                acc2(dst, fresh, pd, td, |p, t| scale * clip(t - p));
            }
        }

        Op::Attention {
            q,
            k,
            v,
            probs,
            mask,
            heads,
            scale,
        } => {
            // S = scale·Q Kᵀ (+ mask), P = softmax_rows(S), C = P V:
            // dV = Pᵀ dC, dP = dC Vᵀ, dS = P ⊙ (dP − rowsum(P ⊙ dP)),
            // dQ = scale·dS K, dK = scale·dSᵀ Q (the mask is a constant)
            let (sq, sk) = (shape(q), shape(k));
            let dims = AttentionDims {
                batch: sq.dim(0),
                heads: heads as usize,
                tq: sq.dim(1),
                tk: sk.dim(1),
                dh: sq.dim(2) / heads as usize,
            };
            let p = data(probs);
            // P and dS are zero where the mask hides a key: the products skip those entries
            let spans = KeySpans::keys_and_queries(dims, mask.map(data));
            if need(q) || need(k) {
                // scale is folded into dS once, so dQ and dK are plain weighted sums
                let mut ds = pool::take_for_overwrite(dims.head_matrices_len());
                row_dots(dims, &spans, g, data(v), &mut ds);
                softmax_rows_backward(dims, &spans, p, &mut ds, scale);
                if need(q) {
                    let (dst, fresh) = store.slot(q, sq);
                    weighted_rows(dims, &spans, &ds, data(k), dst, fresh);
                }
                if need(k) {
                    let (dst, fresh) = store.slot(k, sk);
                    weighted_rows_transposed(dims, &spans, &ds, data(q), dst, fresh);
                }
                pool::give_back(ds);
            }
            if need(v) {
                let (dst, fresh) = store.slot(v, shape(v));
                weighted_rows_transposed(dims, &spans, p, g, dst, fresh);
            }
        }
    }
}

fn opnd<T: Float>(d: &[T], dims: (usize, usize), t: bool) -> MatOperand<'_, T> {
    MatOperand::new(d, dims.0, dims.1, t)
}

/// `dst (=|+=) g` where `mask == keep`, 0 elsewhere.
fn masked_acc<T: Float>(dst: &mut [T], fresh: bool, g: &[T], mask: &[u32], keep: u32) {
    for ((d, &g), &m) in dst.iter_mut().zip(g).zip(mask) {
        let v = if m == keep { g } else { T::ZERO };
        if fresh { *d = v } else { *d += v }
    }
}
