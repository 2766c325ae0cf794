//! The output map `y = C x` of the closed loop.

use nalgebra::{DMatrix, DVectorView, DVectorViewMut};

use crate::error::{Error, Result};

/// `y = C x`: a selection of state entries when `C` is one (the usual case: measured trays),
/// which costs `p` instead of `p n` per evaluation; a dense product otherwise.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    Select(Vec<usize>),
    Dense(DMatrix<f64>),
}

impl Output {
    /// From the row-major `p x n` matrix `c` (`p = 0` is allowed: no outputs).
    pub fn new(c: &[f64], n: usize) -> Result<Self> {
        if n == 0 || c.len() % n != 0 {
            return Err(Error::invalid("C", format!("an output matrix with {n} columns")));
        }
        crate::error::check_finite("C", c)?;
        let pick: Option<Vec<usize>> = c
            .chunks_exact(n)
            .map(|r| {
                let mut nz = (0..n).filter(|&i| r[i] != 0.0);
                match (nz.next(), nz.next()) {
                    (Some(i), None) if r[i] == 1.0 => Some(i),
                    _ => None,
                }
            })
            .collect();
        Ok(match pick {
            Some(idx) => Output::Select(idx),
            None => Output::Dense(DMatrix::from_row_slice(c.len() / n, n, c)),
        })
    }

    pub fn n_outputs(&self) -> usize {
        match self {
            Output::Select(idx) => idx.len(),
            Output::Dense(c) => c.nrows(),
        }
    }

    #[inline]
    pub fn apply(&self, x: &[f64], y: &mut [f64]) {
        match self {
            Output::Select(idx) => {
                for (yk, &i) in y.iter_mut().zip(idx) {
                    *yk = x[i];
                }
            }
            Output::Dense(c) => {
                let (p, n) = c.shape();
                DVectorViewMut::from_slice(y, p).gemv(1.0, c, &DVectorView::from_slice(x, n), 0.0)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn selection_and_dense_maps_agree_with_the_product() {
        let x = [0.5, -1.0, 2.0];
        let mut y = [0.0; 2];
        let sel = Output::new(&[0.0, 1.0, 0.0, 0.0, 0.0, 1.0], 3).unwrap();
        assert!(matches!(sel, Output::Select(_)));
        sel.apply(&x, &mut y);
        assert_eq!(y, [-1.0, 2.0]);
        let dense = Output::new(&[1.0, 1.0, 0.0, 0.0, 0.0, 2.0], 3).unwrap();
        assert!(matches!(dense, Output::Dense(_)));
        dense.apply(&x, &mut y);
        assert_eq!(y, [-0.5, 4.0]);
        assert_eq!(Output::new(&[], 3).unwrap().n_outputs(), 0);
        assert!(Output::new(&[1.0, 2.0], 3).is_err());
        assert!(Output::new(&[f64::NAN, 0.0, 0.0], 3).is_err());
    }
}
