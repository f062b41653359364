//! Trainable parameters: values plus a gradient slot that backward ops of the dfdx tape fill.
//!
//! Why not dfdx tensors: dfdx 0.13 keeps a tensor's storage private to the crate, so an op of
//! our own could only read a parameter by copying it (34 MB per call for the fusion layer), and
//! its module/optimiser machinery handles compile-time shapes only. A [`Param`] shares its
//! values with the backward ops through an `Arc` (no copy) and collects its gradient in a slot
//! of its own; dfdx still records and runs the tape and holds the activations' gradients.

use std::sync::{Arc, Mutex, MutexGuard, PoisonError};

use crate::grad::GradSlot;
use crate::PolicyError;

/// A named parameter tensor (f32, row-major, shape given by `shape`).
#[derive(Debug)]
pub struct Param {
    name: String,
    shape: Vec<usize>,
    value: Arc<Vec<f32>>,
    grad: Arc<Mutex<GradSlot>>,
}

impl Param {
    /// A parameter named `name` (checkpoint key, e.g. `conv.0.weight`) of the given row-major
    /// shape. Fails if `values` does not hold exactly `shape.product()` elements.
    pub fn new(name: impl Into<String>, shape: Vec<usize>, values: Vec<f32>) -> Result<Self, PolicyError> {
        let name = name.into();
        let expected: usize = shape.iter().product();
        if values.len() != expected {
            return Err(PolicyError::Input {
                what: "parameter values",
                expected: format!("{expected} values for `{name}` of shape {shape:?}"),
                found: format!("{} values", values.len()),
            });
        }
        Ok(Self { name, shape, value: Arc::new(values), grad: Arc::default() })
    }

    /// The name used in checkpoints, e.g. `conv.0.weight`.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The shape (row-major).
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    /// The values.
    pub fn values(&self) -> &[f32] {
        &self.value
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.value.len()
    }

    /// Whether the parameter has no elements.
    pub fn is_empty(&self) -> bool {
        self.value.is_empty()
    }

    /// A shared handle to the values, for a backward op.
    pub(crate) fn shared_values(&self) -> Arc<Vec<f32>> {
        Arc::clone(&self.value)
    }

    /// A shared handle to the gradient slot, for a backward op.
    pub(crate) fn shared_grad(&self) -> Arc<Mutex<GradSlot>> {
        Arc::clone(&self.grad)
    }

    /// Locks the gradient slot.
    pub(crate) fn grad(&self) -> MutexGuard<'_, GradSlot> {
        lock(&self.grad)
    }

    /// Whether a gradient was accumulated since the last update.
    pub(crate) fn has_grad(&self) -> bool {
        !self.grad().is_empty()
    }

    /// Plain SGD, `w -= learning_rate * grad`, then forgets the gradient. Returns `false` (and
    /// changes nothing) when there is no gradient.
    pub(crate) fn sgd_update(&mut self, learning_rate: f32) -> bool {
        let grad = Arc::clone(&self.grad);
        let cols = self.cols();
        lock(&grad).apply_sgd(Arc::make_mut(&mut self.value).as_mut_slice(), cols, learning_rate)
    }

    /// Forgets any accumulated gradient.
    pub(crate) fn clear_grad(&self) {
        self.grad().clear();
    }

    /// Length of the last axis (the row length of the row-major values).
    pub(crate) fn cols(&self) -> usize {
        self.shape.last().copied().unwrap_or(1).max(1)
    }

    /// A copy of the accumulated gradient, if any (for tests and diagnostics).
    pub fn grad_values(&self) -> Option<Vec<f32>> {
        self.grad().to_dense(self.len(), self.cols())
    }
}

impl Clone for Param {
    /// An independent copy: same values, empty gradient.
    fn clone(&self) -> Self {
        Self {
            name: self.name.clone(),
            shape: self.shape.clone(),
            value: Arc::new(self.value.to_vec()),
            grad: Arc::default(),
        }
    }
}

/// Locks a gradient slot; a panic in another thread while it held the lock left plain numbers
/// behind, so the poison is ignored.
pub(crate) fn lock(slot: &Mutex<GradSlot>) -> MutexGuard<'_, GradSlot> {
    slot.lock().unwrap_or_else(PoisonError::into_inner)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clone_is_independent() {
        assert!(Param::new("w", vec![3], vec![1.0, 2.0]).is_err());
        let mut a = Param::new("w", vec![2], vec![1.0, 2.0]).unwrap();
        a.grad().add(&[1.0, 1.0]);
        let b = a.clone();
        assert!(a.sgd_update(1.0));
        assert_eq!(a.values(), &[0.0, 1.0]);
        assert_eq!(b.values(), &[1.0, 2.0]);
        assert!(b.grad_values().is_none() && a.grad_values().is_none());
    }
}
