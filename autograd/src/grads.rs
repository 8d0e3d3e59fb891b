//! `Grads`: the gradients a backward sweep produced, by parameter and by input leaf.

use std::collections::HashMap;

use crate::{Float, Param, ParamId, Tensor, Var};

/// Gradients of one backward pass. Storage is in graph order, so every sum over it (global
/// norm, clipping) is deterministic; lookups go through an index.
pub struct Grads<T: Float = f32> {
    params: Vec<(ParamId, Tensor<T>)>,
    param_index: HashMap<ParamId, usize>,
    inputs: Vec<(Var, Tensor<T>)>,
}

impl<T: Float> Default for Grads<T> {
    fn default() -> Self {
        Grads {
            params: Vec::new(),
            param_index: HashMap::new(),
            inputs: Vec::new(),
        }
    }
}

impl<T: Float> Grads<T> {
    pub(crate) fn insert_param(&mut self, id: ParamId, g: Tensor<T>) {
        self.param_index.insert(id, self.params.len());
        self.params.push((id, g));
    }
    pub(crate) fn insert_input(&mut self, v: Var, g: Tensor<T>) {
        self.inputs.push((v, g));
    }
    /// Gradient of a parameter, `None` if it did not reach the loss (like PyTorch's `None`).
    pub fn of(&self, p: &Param<T>) -> Option<&Tensor<T>> {
        self.of_id(p.id())
    }
    /// Gradient of the parameter with id `id`, for callers that hold only the id (as
    /// [`Grads::iter`] yields it); `None` if that parameter did not reach the loss.
    pub fn of_id(&self, id: ParamId) -> Option<&Tensor<T>> {
        self.param_index.get(&id).map(|&i| &self.params[i].1)
    }
    /// Gradient of an `input` leaf.
    pub fn of_input(&self, v: Var) -> Option<&Tensor<T>> {
        self.inputs.iter().find(|(u, _)| *u == v).map(|(_, g)| g)
    }
    /// Number of parameters with a gradient.
    pub fn len(&self) -> usize {
        self.params.len()
    }
    /// Whether no parameter received a gradient.
    pub fn is_empty(&self) -> bool {
        self.params.is_empty()
    }
    /// Parameter gradients in graph order.
    pub fn iter(&self) -> impl Iterator<Item = (ParamId, &Tensor<T>)> {
        self.params.iter().map(|(id, g)| (*id, g))
    }
    /// √(Σ g²) over every parameter gradient (accumulated in f64).
    pub fn global_norm(&self) -> T {
        let s: f64 = self
            .params
            .iter()
            .flat_map(|(_, g)| g.data())
            .map(|v| v.to_f64() * v.to_f64())
            .sum();
        T::from_f64(s.sqrt())
    }
    /// Scales all parameter gradients so the global norm is at most `max_norm` (PyTorch's
    /// `clip_grad_norm_`, including its 1e-6 in the denominator); returns the norm before.
    pub fn clip_global_norm(&mut self, max_norm: T) -> T {
        let norm = self.global_norm();
        let coef = max_norm.to_f64() / (norm.to_f64() + 1e-6);
        if coef < 1.0 {
            let c = T::from_f64(coef);
            for (_, g) in &mut self.params {
                g.data_mut().iter_mut().for_each(|v| *v *= c);
            }
        }
        norm
    }
    /// `clip_global_norm` for each of `members` independent models stacked along every
    /// gradient's leading axis (an ensemble: slice i of every tensor is member i's), so
    /// clipping one member never scales another's step; returns the members' norms before.
    #[track_caller]
    pub fn clip_norm_per_member(&mut self, max_norm: T, members: usize) -> Vec<T> {
        let mut sums = vec![0f64; members];
        for (_, g) in &self.params {
            assert!(
                g.dims().first() == Some(&members),
                "clip_norm_per_member: a gradient of shape {:?} is not stacked over {members} members",
                g.dims()
            );
            let per = g.data().len() / members;
            for (i, chunk) in g.data().chunks(per).enumerate() {
                sums[i] += chunk.iter().map(|v| v.to_f64() * v.to_f64()).sum::<f64>();
            }
        }
        let norms: Vec<f64> = sums.iter().map(|s| s.sqrt()).collect();
        for (_, g) in &mut self.params {
            let per = g.data().len() / members;
            for (chunk, norm) in g.data_mut().chunks_mut(per).zip(&norms) {
                let coef = max_norm.to_f64() / (norm + 1e-6);
                if coef < 1.0 {
                    let c = T::from_f64(coef);
                    chunk.iter_mut().for_each(|v| *v *= c);
                }
            }
        }
        norms.into_iter().map(T::from_f64).collect()
    }
    /// Adds another pass's gradients into these (for losses built in separate graphs).
    pub fn accumulate(&mut self, other: Grads<T>) {
        for (id, g) in other.params {
            match self.param_index.get(&id) {
                Some(&i) => self.params[i]
                    .1
                    .data_mut()
                    .iter_mut()
                    .zip(g.data())
                    .for_each(|(a, &b)| *a += b),
                None => self.insert_param(id, g),
            }
        }
    }
}
