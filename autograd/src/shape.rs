//! `Shape`: up to four dimensions, stored inline (no heap), `Copy`.

use std::fmt;

use serde::{Deserialize, Serialize};

/// The largest rank a tensor may have. Broadcasting, permutes and batched matmul all work up to it.
pub const MAX_RANK: usize = 4;

/// Dimensions of a row-major tensor, rank 0..=4.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "ShapeRepr", into = "ShapeRepr")]
pub struct Shape {
    dims: [usize; MAX_RANK],
    rank: u8,
}

impl Shape {
    /// A shape from its dimensions; panics past rank 4.
    #[track_caller]
    pub fn new(dims: &[usize]) -> Self {
        assert!(
            dims.len() <= MAX_RANK,
            "Shape::new: rank {} exceeds the maximum rank {MAX_RANK} (dims {dims:?})",
            dims.len()
        );
        let mut d = [1usize; MAX_RANK];
        d[..dims.len()].copy_from_slice(dims);
        Shape {
            dims: d,
            rank: dims.len() as u8,
        }
    }
    /// The rank-0 shape of a scalar.
    pub fn scalar() -> Self {
        Shape::new(&[])
    }
    /// The dimensions, outermost first (empty for a scalar).
    pub fn dims(&self) -> &[usize] {
        &self.dims[..self.rank as usize]
    }
    /// Number of dimensions, 0..=4.
    pub fn rank(&self) -> usize {
        self.rank as usize
    }
    /// Number of elements (1 for a scalar).
    pub fn numel(&self) -> usize {
        self.dims().iter().product()
    }
    /// Dimension `axis`; panics with the shape if out of range.
    #[track_caller]
    pub fn dim(&self, axis: usize) -> usize {
        assert!(
            axis < self.rank(),
            "axis {axis} out of range for shape {self}"
        );
        self.dims[axis]
    }
    /// The last dimension (1 for a scalar).
    pub fn last(&self) -> usize {
        if self.rank == 0 {
            1
        } else {
            self.dims[self.rank as usize - 1]
        }
    }
    /// Splits the shape around `axis` into (product of dims before, dim, product of dims after):
    /// the (outer, len, inner) view every axis-wise kernel uses.
    pub fn split_at_axis(&self, axis: usize) -> (usize, usize, usize) {
        let d = self.dims();
        (
            d[..axis].iter().product(),
            d[axis],
            d[axis + 1..].iter().product(),
        )
    }
    /// The same shape with dim `axis` replaced by `len`.
    pub fn with_dim(&self, axis: usize, len: usize) -> Shape {
        let mut s = *self;
        s.dims[axis] = len;
        s
    }
    /// The same shape with dim `axis` removed.
    pub fn without_dim(&self, axis: usize) -> Shape {
        let mut d: Vec<usize> = self.dims().to_vec();
        d.remove(axis);
        Shape::new(&d)
    }
    /// The same shape with a new dim of size 1 inserted at `axis`.
    #[track_caller]
    pub fn with_inserted(&self, axis: usize, len: usize) -> Shape {
        let mut d: Vec<usize> = self.dims().to_vec();
        d.insert(axis, len);
        Shape::new(&d)
    }
    /// Dims left-padded with ones to rank 4 (for broadcasting and permutes).
    pub fn padded(&self) -> [usize; MAX_RANK] {
        let r = self.rank();
        let mut out = [1usize; MAX_RANK];
        out[MAX_RANK - r..].copy_from_slice(self.dims());
        out
    }
    /// Row-major strides of `padded()`.
    pub fn padded_strides(&self) -> [usize; MAX_RANK] {
        let d = self.padded();
        let mut s = [1usize; MAX_RANK];
        for i in (0..MAX_RANK - 1).rev() {
            s[i] = s[i + 1] * d[i + 1];
        }
        s
    }
}

impl From<&[usize]> for Shape {
    fn from(d: &[usize]) -> Self {
        Shape::new(d)
    }
}
impl<const N: usize> From<[usize; N]> for Shape {
    fn from(d: [usize; N]) -> Self {
        Shape::new(&d)
    }
}
impl<const N: usize> From<&[usize; N]> for Shape {
    fn from(d: &[usize; N]) -> Self {
        Shape::new(d)
    }
}
impl From<Vec<usize>> for Shape {
    fn from(d: Vec<usize>) -> Self {
        Shape::new(&d)
    }
}

/// On disk a shape is its list of dims; a rank above 4 is a load error, not a panic.
#[derive(Serialize, Deserialize)]
struct ShapeRepr(Vec<usize>);

impl TryFrom<ShapeRepr> for Shape {
    type Error = String;
    fn try_from(r: ShapeRepr) -> Result<Self, String> {
        if r.0.len() > MAX_RANK {
            return Err(format!(
                "shape {:?} has rank {} > {MAX_RANK}",
                r.0,
                r.0.len()
            ));
        }
        Ok(Shape::new(&r.0))
    }
}
impl From<Shape> for ShapeRepr {
    fn from(s: Shape) -> Self {
        ShapeRepr(s.dims().to_vec())
    }
}

impl fmt::Display for Shape {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:?}", self.dims())
    }
}
impl fmt::Debug for Shape {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:?}", self.dims())
    }
}

/// The NumPy broadcast of two shapes, or `None` if they are incompatible.
pub fn broadcast_shapes(a: Shape, b: Shape) -> Option<Shape> {
    let rank = a.rank().max(b.rank());
    let (pa, pb) = (a.padded(), b.padded());
    let mut out = [1usize; MAX_RANK];
    for i in 0..MAX_RANK {
        out[i] = match (pa[i], pb[i]) {
            (x, y) if x == y => x,
            (1, y) => y,
            (x, 1) => x,
            _ => return None,
        };
    }
    Some(Shape::new(&out[MAX_RANK - rank..]))
}
