//! The host tensor: a shape and contiguous row-major f32 data.

use crate::core::error::{Error, Result};
use std::sync::Arc;

/// A dense, contiguous, row-major f32 tensor on the host. Cloning is cheap (shared data).
#[derive(Clone, Debug, PartialEq)]
pub struct Tensor {
    shape: Vec<usize>,
    data: Arc<Vec<f32>>,
}

impl Tensor {
    /// Fails with [`Error::NonFinite`] naming `stage` and `tensor` when a value is NaN or
    /// infinite.
    pub fn check_finite(&self, stage: &'static str, tensor: impl FnOnce() -> String) -> Result<()> {
        let Some(first) = self.data().iter().position(|v| !v.is_finite()) else { return Ok(()) };
        let count = self.data()[first..].iter().filter(|v| !v.is_finite()).count();
        Err(Error::NonFinite { stage, tensor: tensor(), count, first })
    }

    /// A tensor of `shape` holding `data`; fails when the element count does not match.
    pub fn new(shape: &[usize], data: Vec<f32>) -> Result<Self> {
        let n: usize = shape.iter().product();
        if n != data.len() {
            return Err(Error::shape("Tensor::new", format!("shape {shape:?} needs {n} elements, got {}", data.len())));
        }
        Ok(Tensor { shape: shape.to_vec(), data: Arc::new(data) })
    }

    /// A tensor of `shape` filled with `value`.
    pub fn full(shape: &[usize], value: f32) -> Self {
        let n = shape.iter().product();
        Tensor { shape: shape.to_vec(), data: Arc::new(vec![value; n]) }
    }

    /// A tensor of `shape` filled with zeros.
    pub fn zeros(shape: &[usize]) -> Self {
        Self::full(shape, 0.0)
    }

    /// A tensor of `shape` whose element `i` is `f(i)` (flat row-major index).
    pub fn from_fn(shape: &[usize], f: impl FnMut(usize) -> f32) -> Self {
        let n: usize = shape.iter().product();
        Tensor { shape: shape.to_vec(), data: Arc::new((0..n).map(f).collect()) }
    }

    /// The dimensions.
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    /// The number of dimensions.
    pub fn rank(&self) -> usize {
        self.shape.len()
    }

    /// The number of elements.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// Whether the tensor has no elements.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// The elements in row-major order.
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// The elements, owned (copied only when shared).
    pub fn into_data(self) -> Vec<f32> {
        Arc::try_unwrap(self.data).unwrap_or_else(|shared| (*shared).clone())
    }

    /// The same data under another shape with the same element count.
    pub fn reshape(&self, shape: &[usize]) -> Result<Self> {
        let n: usize = shape.iter().product();
        if n != self.len() {
            return Err(Error::shape(
                "reshape",
                format!("cannot view {:?} ({} elements) as {shape:?}", self.shape, self.len()),
            ));
        }
        Ok(Tensor { shape: shape.to_vec(), data: self.data.clone() })
    }

    /// Row-major strides of the shape, in elements.
    pub fn strides(&self) -> Vec<usize> {
        contiguous_strides(&self.shape)
    }
}

/// Row-major strides, in elements, of a contiguous tensor of `shape`.
pub fn contiguous_strides(shape: &[usize]) -> Vec<usize> {
    let mut strides = vec![1; shape.len()];
    for i in (0..shape.len().saturating_sub(1)).rev() {
        strides[i] = strides[i + 1] * shape[i + 1];
    }
    strides
}

/// Largest absolute difference between two equally shaped tensors, and the largest absolute
/// value of `expected` (so that callers can state errors relative to the output range).
pub fn max_abs_diff(actual: &Tensor, expected: &Tensor) -> Result<(f32, f32)> {
    if actual.shape() != expected.shape() {
        return Err(Error::shape("max_abs_diff", format!("{:?} vs {:?}", actual.shape(), expected.shape())));
    }
    let mut diff = 0.0f32;
    let mut range = 0.0f32;
    for (a, e) in actual.data().iter().zip(expected.data()) {
        let d = (a - e).abs();
        diff = if d.is_nan() { f32::INFINITY } else { diff.max(d) };
        range = range.max(e.abs());
    }
    Ok((diff, range))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strides_are_row_major() {
        assert_eq!(contiguous_strides(&[2, 3, 4]), vec![12, 4, 1]);
        assert_eq!(contiguous_strides(&[]), Vec::<usize>::new());
    }

    #[test]
    fn new_checks_length() {
        assert!(Tensor::new(&[2, 2], vec![0.0; 3]).is_err());
        let t = Tensor::new(&[2, 2], vec![1.0, 2.0, 3.0, 4.0]).unwrap();
        assert_eq!(t.reshape(&[4]).unwrap().data(), &[1.0, 2.0, 3.0, 4.0]);
        assert!(t.reshape(&[3]).is_err());
    }
}
