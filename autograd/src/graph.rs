//! The per-step graph (tape).
//!
//! Invariants:
//! - Nodes live in one arena `Vec`, and **insertion order is a topological order**: an op's
//!   inputs always exist before the op. Backward is a plain reverse loop over indices.
//! - A `Var` is an index into the graph that made it and means nothing in any other graph.
//! - Ops are a `Copy` enum (`Op`); all derivatives live in one `match` in `backward.rs`.
//! - Parameters enter as borrowed leaves (no copy); reshape and detach alias another node's
//!   data; every other op owns a pooled output buffer.
//! - A node requires a gradient iff the graph records and at least one input requires one.
//!   `Graph::inference()` records nothing: same values, no gradients, `backward` panics.
//!
//! Error policy (the whole crate): programming errors — shape mismatches, out-of-range axes or
//! indices, a `Var` from another graph, a non-scalar `backward` — **panic** with a message that
//! names the op and the shapes involved (`matmul: lhs [256, 17] vs rhs [16, 256]: inner dims
//! differ`). They are bugs to fix, not conditions to recover from; `Result` is reserved for
//! I/O and deserialisation at crate boundaries.

use crate::{Float, Param, ParamId, Shape, Tensor};

/// A handle to a node of one `Graph`. `Copy`; valid only in the graph that made it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Var(pub(crate) u32);

impl Var {
    /// Position in the graph's arena (for debugging output).
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

/// A range into the graph's side arena of integers (indices, masks, input lists).
#[derive(Clone, Copy, Debug)]
pub(crate) struct AuxRange {
    pub start: u32,
    pub len: u32,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum LeafKind {
    Constant,
    Input,
    Param(ParamId),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum BinaryOp {
    Add,
    Sub,
    Mul,
    Div,
    Minimum,
    Maximum,
}

impl BinaryOp {
    pub fn name(self) -> &'static str {
        match self {
            BinaryOp::Add => "add",
            BinaryOp::Sub => "sub",
            BinaryOp::Mul => "mul",
            BinaryOp::Div => "div",
            BinaryOp::Minimum => "minimum",
            BinaryOp::Maximum => "maximum",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum UnaryOp<T> {
    Exp,
    Log,
    Sqrt,
    Abs,
    Square,
    Tanh,
    Sigmoid,
    Relu,
    LeakyRelu(T),
    Elu(T),
    Softplus,
    GeluTanh,
    GeluErf,
    Clamp(T, T),
    Powf(T),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum ReduceOp {
    Sum,
    Mean,
    Max,
    Min,
}

/// What produced a node. `Copy`, no heap; variable-length data sits in `aux`.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Op<T> {
    Leaf(LeafKind),
    /// A no-gradient alias of another node.
    Detach,
    Reshape(Var),
    Binary(BinaryOp, Var, Var),
    /// y = scale·x + shift (add_scalar, mul_scalar, neg, rsub_scalar).
    Affine {
        x: Var,
        scale: T,
    },
    Unary(UnaryOp<T>, Var),
    /// `axis: None` reduces every element; keepdim only changes the output shape.
    Reduce {
        x: Var,
        kind: ReduceOp,
        axis: Option<u8>,
    },
    Softmax {
        x: Var,
        axis: u8,
    },
    LogSoftmax {
        x: Var,
        axis: u8,
    },
    LogSumExp {
        x: Var,
        axis: u8,
    },
    MatMul {
        a: Var,
        b: Var,
        ta: bool,
        tb: bool,
    },
    Linear {
        x: Var,
        w: Var,
        b: Option<Var>,
    },
    EnsembleLinear {
        x: Var,
        w: Var,
        b: Option<Var>,
    },
    Permute {
        x: Var,
        perm: [u8; 4],
    },
    Concat {
        inputs: AuxRange,
        axis: u8,
    },
    Narrow {
        x: Var,
        axis: u8,
        start: u32,
    },
    Gather {
        x: Var,
        axis: u8,
        idx: AuxRange,
    },
    IndexSelect {
        x: Var,
        axis: u8,
        idx: AuxRange,
    },
    Where {
        mask: AuxRange,
        a: Var,
        b: Var,
    },
    MaskedFill {
        x: Var,
        mask: AuxRange,
    },
    Mse {
        pred: Var,
        target: Var,
    },
    /// fused layer norm over the last axis; row statistics are recomputed in backward
    LayerNorm {
        x: Var,
        gamma: Var,
        beta: Var,
        eps: T,
    },
    Huber {
        pred: Var,
        target: Var,
        delta: T,
    },
    /// fused multi-head attention; `probs` is its saved softmax `[B, H, Tq, Tk]`, a constant,
    /// and `mask` its additive mask (a constant; the backward pass skips what it hides)
    Attention {
        q: Var,
        k: Var,
        v: Var,
        probs: Var,
        mask: Option<Var>,
        heads: u32,
        scale: T,
    },
}

pub(crate) enum Value<'a, T: Float> {
    Owned(Tensor<T>),
    Borrowed(&'a Tensor<T>),
    /// Shares the data of node `.0` (always an Owned or Borrowed node) under shape `.1`.
    Alias(u32, Shape),
}

pub(crate) struct Node<'a, T: Float> {
    pub value: Value<'a, T>,
    pub op: Op<T>,
    pub requires_grad: bool,
}

/// A read-only look at a node's value: its shape and row-major data.
#[derive(Clone, Copy, Debug)]
pub struct View<'g, T: Float> {
    shape: Shape,
    data: &'g [T],
}

impl<'g, T: Float> View<'g, T> {
    /// Shape of the viewed value.
    pub fn shape(&self) -> Shape {
        self.shape
    }
    /// Dimensions of the viewed value, outermost first (empty for a scalar).
    pub fn dims(&self) -> &[usize] {
        self.shape.dims()
    }
    /// The elements in row-major order, borrowed for as long as the graph (`'g`).
    pub fn data(&self) -> &'g [T] {
        self.data
    }
    /// The single element; panics if there is not exactly one.
    #[track_caller]
    pub fn item(&self) -> T {
        assert_eq!(
            self.data.len(),
            1,
            "item: value of shape {} has {} elements, not 1",
            self.shape,
            self.data.len()
        );
        self.data[0]
    }
    /// An owned copy.
    pub fn to_tensor(&self) -> Tensor<T> {
        let mut t = Tensor::zeros(self.shape);
        t.data_mut().copy_from_slice(self.data);
        t
    }
}

/// A per-step computation graph over borrowed parameters. Build it, run `backward`, drop it.
pub struct Graph<'a, T: Float = f32> {
    pub(crate) nodes: Vec<Node<'a, T>>,
    pub(crate) aux: Vec<u32>,
    /// (parameter, tracked?) -> its leaf, so a module run twice shares one leaf per parameter.
    params: Vec<(ParamId, bool, Var)>,
    recording: bool,
    frozen_depth: u32,
}

impl<'a, T: Float> Default for Graph<'a, T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<'a, T: Float> Graph<'a, T> {
    /// A graph that records a tape for `backward`.
    pub fn new() -> Self {
        Self::with_capacity(64)
    }
    /// Records, with room for `nodes` nodes (pass the previous step's `len()` as a hint).
    pub fn with_capacity(nodes: usize) -> Self {
        Graph {
            nodes: Vec::with_capacity(nodes),
            aux: Vec::new(),
            params: Vec::new(),
            recording: true,
            frozen_depth: 0,
        }
    }
    /// A graph that computes values only: for acting, targets and evaluation.
    pub fn inference() -> Self {
        let mut g = Self::with_capacity(64);
        g.recording = false;
        g
    }
    /// Whether ops are recorded for `backward`: true for [`Graph::new`] and
    /// [`Graph::with_capacity`], false for [`Graph::inference`].
    pub fn is_recording(&self) -> bool {
        self.recording
    }
    /// Number of nodes so far.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }
    /// Whether no node has been added yet.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    // ---------------------------------------------------------------- leaves

    /// A leaf that never gets a gradient (observations, targets, masks).
    pub fn constant(&mut self, t: Tensor<T>) -> Var {
        self.push_node(Value::Owned(t), Op::Leaf(LeafKind::Constant), false)
    }
    /// A constant leaf that borrows its tensor instead of taking it (no copy).
    pub fn constant_ref(&mut self, t: &'a Tensor<T>) -> Var {
        self.push_node(Value::Borrowed(t), Op::Leaf(LeafKind::Constant), false)
    }
    /// A leaf that wants a gradient, reported by `Grads::of_input` (gradient checks, inputs).
    pub fn input(&mut self, t: Tensor<T>) -> Var {
        let rg = self.recording;
        self.push_node(Value::Owned(t), Op::Leaf(LeafKind::Input), rg)
    }
    /// A borrowed parameter leaf; untracked (no gradient) inside `frozen`. De-duplicated, so a
    /// module used twice in one graph accumulates into one gradient.
    pub fn param(&mut self, p: &'a Param<T>) -> Var {
        let tracked = self.recording && self.frozen_depth == 0;
        if let Some(&(_, _, v)) = self
            .params
            .iter()
            .find(|(id, t, _)| *id == p.id() && *t == tracked)
        {
            return v;
        }
        let v = self.push_node(
            Value::Borrowed(&p.value),
            Op::Leaf(LeafKind::Param(p.id())),
            tracked,
        );
        self.params.push((p.id(), tracked, v));
        v
    }
    /// Runs `f` with parameters entering untracked: gradients still flow through the
    /// activations to tracked inputs upstream, but no parameter first used inside gets one
    /// (the SAC actor loss through the critic).
    pub fn frozen<R>(&mut self, f: impl FnOnce(&mut Self) -> R) -> R {
        self.frozen_depth += 1;
        let r = f(self);
        self.frozen_depth -= 1;
        r
    }
    /// The same value, with no gradient flowing back through it (zero-copy).
    #[track_caller]
    pub fn detach(&mut self, x: Var) -> Var {
        let root = self.alias_root(x);
        let shape = self.shape(x);
        self.push_node(Value::Alias(root, shape), Op::Detach, false)
    }
    /// `[n, classes]` one-hot rows as a constant; panics on an out-of-range index.
    #[track_caller]
    pub fn one_hot(&mut self, indices: &[usize], classes: usize) -> Var {
        self.constant(Tensor::one_hot(indices, classes))
    }

    // ---------------------------------------------------------------- values

    #[track_caller]
    pub(crate) fn node(&self, v: Var) -> &Node<'a, T> {
        match self.nodes.get(v.0 as usize) {
            Some(n) => n,
            None => panic!(
                "Var #{} does not belong to this graph (it has {} nodes)",
                v.0,
                self.nodes.len()
            ),
        }
    }
    /// Shape of node `v`; panics if `v` does not belong to this graph.
    #[track_caller]
    pub fn shape(&self, v: Var) -> Shape {
        value_shape(self.node(v))
    }
    /// Row-major data of node `v` (a zero-copy node such as a reshape or `detach` reads its
    /// source's buffer); panics if `v` does not belong to this graph.
    #[track_caller]
    pub fn data(&self, v: Var) -> &[T] {
        self.node(v);
        value_data(&self.nodes, v.0 as usize)
    }
    /// Shape and data of a node.
    #[track_caller]
    pub fn value(&self, v: Var) -> View<'_, T> {
        View {
            shape: self.shape(v),
            data: self.data(v),
        }
    }
    /// The single element of a one-element node.
    #[track_caller]
    pub fn item(&self, v: Var) -> T {
        self.value(v).item()
    }
    pub(crate) fn requires_grad(&self, v: Var) -> bool {
        self.nodes[v.0 as usize].requires_grad
    }
    pub(crate) fn alias_root(&self, v: Var) -> u32 {
        match self.node(v).value {
            Value::Alias(r, _) => r,
            _ => v.0,
        }
    }

    // ---------------------------------------------------------------- building

    fn push_node(&mut self, value: Value<'a, T>, op: Op<T>, requires_grad: bool) -> Var {
        assert!(self.nodes.len() < u32::MAX as usize, "graph too large");
        let v = Var(self.nodes.len() as u32);
        self.nodes.push(Node {
            value,
            op,
            requires_grad,
        });
        v
    }
    /// Appends an op node whose output is `out`; it needs a gradient iff any input does.
    pub(crate) fn push_op(&mut self, out: Tensor<T>, op: Op<T>, inputs: &[Var]) -> Var {
        let rg = self.recording && inputs.iter().any(|&i| self.requires_grad(i));
        self.push_node(Value::Owned(out), op, rg)
    }
    /// Appends an alias of `x`'s data with a new shape.
    pub(crate) fn push_alias(&mut self, x: Var, shape: Shape, op: Op<T>) -> Var {
        let root = self.alias_root(x);
        let rg = self.recording && self.requires_grad(x);
        self.push_node(Value::Alias(root, shape), op, rg)
    }
    /// Stores integers in the side arena.
    pub(crate) fn push_aux(&mut self, values: impl IntoIterator<Item = u32>) -> AuxRange {
        let start = self.aux.len();
        self.aux.extend(values);
        AuxRange {
            start: start as u32,
            len: (self.aux.len() - start) as u32,
        }
    }
}

pub(crate) fn value_shape<T: Float>(n: &Node<'_, T>) -> Shape {
    match &n.value {
        Value::Owned(t) => t.shape(),
        Value::Borrowed(t) => t.shape(),
        Value::Alias(_, s) => *s,
    }
}

pub(crate) fn value_data<'n, T: Float>(nodes: &'n [Node<'_, T>], i: usize) -> &'n [T] {
    match &nodes[i].value {
        Value::Owned(t) => t.data(),
        Value::Borrowed(t) => t.data(),
        Value::Alias(r, _) => value_data(nodes, *r as usize),
    }
}

pub(crate) fn aux_slice(aux: &[u32], r: AuxRange) -> &[u32] {
    &aux[r.start as usize..(r.start + r.len) as usize]
}
