//! `Tensor`: an owned, contiguous, row-major buffer plus its shape. No strides, no views.

use std::fmt;

use serde::{Deserialize, Deserializer, Serialize};

use crate::kernels::matmul::{MatOperand, gemm};
use crate::pool;
use crate::{Float, Shape};

/// A dense row-major tensor of rank 0..=4. Plain data: `Clone` copies, `Send + Sync`.
/// Its buffer returns to the thread-local pool when dropped.
#[derive(PartialEq, Serialize)]
pub struct Tensor<T: Float = f32> {
    shape: Shape,
    data: Vec<T>,
}

impl<T: Float> Tensor<T> {
    /// All zeros.
    pub fn zeros(shape: impl Into<Shape>) -> Self {
        let shape = shape.into();
        Tensor {
            data: pool::take_zeroed(shape.numel()),
            shape,
        }
    }
    /// Every element `v`.
    pub fn full(shape: impl Into<Shape>, v: T) -> Self {
        let shape = shape.into();
        let mut data = pool::take_for_overwrite(shape.numel());
        data.fill(v);
        Tensor { shape, data }
    }
    /// A rank-0 tensor.
    pub fn scalar(v: T) -> Self {
        Tensor {
            shape: Shape::scalar(),
            data: vec![v],
        }
    }
    /// Wraps `data` (row-major) with `shape`; panics if the lengths differ.
    #[track_caller]
    pub fn from_vec(shape: impl Into<Shape>, data: Vec<T>) -> Self {
        let shape = shape.into();
        assert_eq!(
            shape.numel(),
            data.len(),
            "Tensor::from_vec: shape {shape} needs {} elements, got {}",
            shape.numel(),
            data.len()
        );
        Tensor { shape, data }
    }
    /// Converts from f64 values (handy for literals in tests).
    #[track_caller]
    pub fn from_f64(shape: impl Into<Shape>, data: &[f64]) -> Self {
        Self::from_vec(shape, data.iter().map(|&v| T::from_f64(v)).collect())
    }
    /// A tensor whose element `i` (row-major) is `f(i)`.
    pub fn from_fn(shape: impl Into<Shape>, mut f: impl FnMut(usize) -> T) -> Self {
        let shape = shape.into();
        let mut data = pool::take_for_overwrite(shape.numel());
        for (i, d) in data.iter_mut().enumerate() {
            *d = f(i);
        }
        Tensor { shape, data }
    }
    /// `[n, classes]` one-hot rows; panics if an index is out of range.
    #[track_caller]
    pub fn one_hot(indices: &[usize], classes: usize) -> Self {
        let mut t = Tensor::zeros([indices.len(), classes]);
        for (row, &i) in indices.iter().enumerate() {
            assert!(
                i < classes,
                "one_hot: index {i} out of range for {classes} classes (row {row})"
            );
            t.data[row * classes + i] = T::ONE;
        }
        t
    }
    /// The shape (a `Copy` value).
    pub fn shape(&self) -> Shape {
        self.shape
    }
    /// The dimensions, outermost first (empty for a scalar).
    pub fn dims(&self) -> &[usize] {
        self.shape.dims()
    }
    /// Number of elements, the product of the dims (1 for a scalar).
    pub fn numel(&self) -> usize {
        self.data.len()
    }
    /// The elements in row-major order.
    pub fn data(&self) -> &[T] {
        &self.data
    }
    /// The elements in row-major order, writable (the shape stays fixed).
    pub fn data_mut(&mut self) -> &mut [T] {
        &mut self.data
    }
    /// Takes the buffer out (it no longer returns to the pool).
    pub fn into_vec(mut self) -> Vec<T> {
        std::mem::take(&mut self.data)
    }
    /// The single element of a one-element tensor; panics otherwise.
    #[track_caller]
    pub fn item(&self) -> T {
        assert_eq!(
            self.data.len(),
            1,
            "Tensor::item: tensor of shape {} has {} elements, not 1",
            self.shape,
            self.data.len()
        );
        self.data[0]
    }
    /// The same data with a new shape of equal size; panics otherwise.
    #[track_caller]
    pub fn reshape(mut self, shape: impl Into<Shape>) -> Self {
        let shape = shape.into();
        assert_eq!(
            shape.numel(),
            self.shape.numel(),
            "reshape: cannot reshape {} into {shape}",
            self.shape
        );
        self.shape = shape;
        self
    }
    /// Elementwise map into a new tensor.
    pub fn map(&self, f: impl Fn(T) -> T) -> Self {
        let mut data = pool::take_for_overwrite(self.numel());
        for (d, &x) in data.iter_mut().zip(&self.data) {
            *d = f(x);
        }
        Tensor {
            shape: self.shape,
            data,
        }
    }
    /// Converts the element type (e.g. f64 reference data to f32).
    pub fn cast<U: Float>(&self) -> Tensor<U> {
        Tensor {
            shape: self.shape,
            data: self.data.iter().map(|v| U::from_f64(v.to_f64())).collect(),
        }
    }
    /// Eager matrix product without a graph: `[m,k]·[k,n]` or batched `[B,m,k]·[B,k,n]`
    /// (a rank-2 side is shared across the batch). For ARS, environments and tests.
    #[track_caller]
    pub fn matmul(&self, rhs: &Self) -> Self {
        let plan =
            crate::kernels::matmul::MatmulPlan::new("matmul", self.shape, rhs.shape, false, false);
        let mut out = Tensor::zeros(plan.out_shape);
        for bi in 0..plan.batch {
            let (ao, bo, co) = plan.offsets(bi);
            gemm(
                &mut out.data[co..co + plan.m * plan.n],
                false,
                MatOperand::new(&self.data[ao..ao + plan.m * plan.k], plan.m, plan.k, false),
                MatOperand::new(&rhs.data[bo..bo + plan.k * plan.n], plan.k, plan.n, false),
                T::ONE,
            );
        }
        out
    }
    /// Largest absolute elementwise difference to `other` (same shape required).
    #[track_caller]
    pub fn max_abs_diff(&self, other: &Self) -> f64 {
        assert_eq!(
            self.shape, other.shape,
            "max_abs_diff: shapes {} and {} differ",
            self.shape, other.shape
        );
        self.data
            .iter()
            .zip(&other.data)
            .map(|(a, b)| (a.to_f64() - b.to_f64()).abs())
            .fold(0.0, f64::max)
    }
}

impl<T: Float> Clone for Tensor<T> {
    fn clone(&self) -> Self {
        let mut data = pool::take_for_overwrite(self.numel());
        data.copy_from_slice(&self.data);
        Tensor {
            shape: self.shape,
            data,
        }
    }
}

impl<T: Float> Drop for Tensor<T> {
    fn drop(&mut self) {
        pool::give_back(std::mem::take(&mut self.data));
    }
}

/// Deserialisation checks that the data length matches the shape, so a corrupt file is an error
/// here and never a panic later.
impl<'de, T: Float> Deserialize<'de> for Tensor<T> {
    fn deserialize<D: Deserializer<'de>>(de: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        struct Raw<T> {
            shape: Shape,
            data: Vec<T>,
        }
        let raw: Raw<T> = Raw::deserialize(de)?;
        if raw.shape.rank() > crate::shape::MAX_RANK || raw.shape.numel() != raw.data.len() {
            return Err(serde::de::Error::custom(format!(
                "tensor of shape {} needs {} elements, file has {}",
                raw.shape,
                raw.shape.numel(),
                raw.data.len()
            )));
        }
        Ok(Tensor {
            shape: raw.shape,
            data: raw.data,
        })
    }
}

impl<T: Float> fmt::Debug for Tensor<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        const SHOWN: usize = 16;
        write!(f, "Tensor<{}>{} ", T::NAME, self.shape)?;
        if self.data.len() <= SHOWN {
            write!(f, "{:?}", self.data)
        } else {
            write!(
                f,
                "{:?} … ({} elements)",
                &self.data[..SHOWN],
                self.data.len()
            )
        }
    }
}
