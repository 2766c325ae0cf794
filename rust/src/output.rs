//! The output map `y = h(x)` of the closed loop and of the nonlinear observer: a selection of
//! states, a dense `C x`, or the bubble-point temperatures of measured trays.

use nalgebra::{DMatrix, DVectorView, DVectorViewMut};

use crate::error::{Error, Result};
use crate::vle::Vle;

/// `y = C x`, or `y_k = T_bubble(x_i)` on selected trays.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// A selection of state entries (the usual case: measured trays), `p` instead of `p n` per
    /// evaluation.
    Select(Vec<usize>),
    Dense(DMatrix<f64>),
    /// Bubble-point temperatures of the selected trays, in the unit of the VLE's Antoine
    /// constants (degC for the presets); `guess` keeps the last bubble points as warm starts.
    Temperature {
        idx: Vec<usize>,
        vle: Vle,
        guess: Vec<f64>,
    },
}

/// The selected column of each row of a row-major `p x n` matrix, when every row is a unit row.
fn selection(c: &[f64], n: usize) -> Option<Vec<usize>> {
    c.chunks_exact(n)
        .map(|r| {
            let mut nz = (0..n).filter(|&i| r[i] != 0.0);
            match (nz.next(), nz.next()) {
                (Some(i), None) if r[i] == 1.0 => Some(i),
                _ => None,
            }
        })
        .collect()
}

fn check_shape(c: &[f64], n: usize) -> Result<()> {
    if n == 0 || c.len() % n != 0 {
        return Err(Error::invalid("C", format!("an output matrix with {n} columns")));
    }
    crate::error::check_finite("C", c)
}

impl Output {
    /// From the row-major `p x n` matrix `c` (`p = 0` is allowed: no outputs).
    pub fn new(c: &[f64], n: usize) -> Result<Self> {
        check_shape(c, n)?;
        Ok(match selection(c, n) {
            Some(idx) => Output::Select(idx),
            None => Output::Dense(DMatrix::from_row_slice(c.len() / n, n, c)),
        })
    }

    /// The bubble-point temperatures of the trays that the unit rows of `c` select.
    pub fn temperature(c: &[f64], n: usize, vle: &Vle) -> Result<Self> {
        check_shape(c, n)?;
        if !vle.has_temperature() {
            return Err(Error::invalid(
                "output",
                "a VLE with a temperature (ModifiedRaoult, e.g. puio.ethanol_water()) for temperature \
                 measurements; constant relative volatility has no bubble-point temperature",
            ));
        }
        let Some(idx) = selection(c, n) else {
            return Err(Error::invalid(
                "C",
                "one measured tray per row (unit rows) for temperature measurements",
            ));
        };
        let guess = vec![f64::NAN; idx.len()];
        Ok(Output::Temperature { idx, vle: vle.clone(), guess })
    }

    /// Whether the map reads a state of length `n`.
    pub fn fits(&self, n: usize) -> bool {
        match self {
            Output::Select(idx) | Output::Temperature { idx, .. } => idx.iter().all(|&i| i < n),
            Output::Dense(c) => c.ncols() == n || c.nrows() == 0,
        }
    }

    pub fn n_outputs(&self) -> usize {
        match self {
            Output::Select(idx) | Output::Temperature { idx, .. } => idx.len(),
            Output::Dense(c) => c.nrows(),
        }
    }

    /// `y = h(x)`. A temperature sensor reads the bubble point of its tray's composition clamped
    /// to [0, 1] (round-off of an integrated state; the plant's range check catches the rest).
    #[inline]
    pub fn apply(&mut self, x: &[f64], y: &mut [f64]) -> Result<()> {
        match self {
            Output::Select(idx) => {
                for (yk, &i) in y.iter_mut().zip(idx.iter()) {
                    *yk = x[i];
                }
            }
            Output::Dense(c) => {
                let (p, n) = c.shape();
                DVectorViewMut::from_slice(y, p).gemv(1.0, c, &DVectorView::from_slice(x, n), 0.0)
            }
            Output::Temperature { idx, vle, guess } => {
                for ((yk, &i), g) in y.iter_mut().zip(idx.iter()).zip(guess.iter_mut()) {
                    let pt = vle.eval(x[i].clamp(0.0, 1.0), *g)?;
                    *g = pt.temperature;
                    *yk = pt.temperature;
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn selection_and_dense_maps_agree_with_the_product() {
        let x = [0.5, -1.0, 2.0];
        let mut y = [0.0; 2];
        let mut sel = Output::new(&[0.0, 1.0, 0.0, 0.0, 0.0, 1.0], 3).unwrap();
        assert!(matches!(sel, Output::Select(_)));
        sel.apply(&x, &mut y).unwrap();
        assert_eq!(y, [-1.0, 2.0]);
        let mut dense = Output::new(&[1.0, 1.0, 0.0, 0.0, 0.0, 2.0], 3).unwrap();
        assert!(matches!(dense, Output::Dense(_)));
        dense.apply(&x, &mut y).unwrap();
        assert_eq!(y, [-0.5, 4.0]);
        assert_eq!(Output::new(&[], 3).unwrap().n_outputs(), 0);
        assert!(Output::new(&[1.0, 2.0], 3).is_err());
        assert!(Output::new(&[f64::NAN, 0.0, 0.0], 3).is_err());
    }

    #[test]
    fn temperatures_are_the_bubble_points_of_the_selected_trays() {
        let vle = Vle::ethanol_water();
        let x = [0.8, 0.3, 0.02];
        let mut out = Output::temperature(&[0.0, 1.0, 0.0, 0.0, 0.0, 1.0], 3, &vle).unwrap();
        let mut y = [0.0; 2];
        for _ in 0..2 {
            // the second pass starts from the warm bubble points and must give the same values
            out.apply(&x, &mut y).unwrap();
            for (yk, xi) in y.iter().zip([x[1], x[2]]) {
                let t = vle.eval(xi, f64::NAN).unwrap().temperature;
                assert!((yk - t).abs() < 1e-9, "{yk} vs {t}");
            }
        }
        assert!(y[1] > y[0] && y[1] < 100.0, "water-rich trays boil hotter: {y:?}");
        let cv = Vle::ConstantVolatility { alpha: 2.0 };
        assert!(Output::temperature(&[1.0, 0.0, 0.0], 3, &cv).is_err());
        assert!(Output::temperature(&[0.5, 0.5, 0.0], 3, &vle).is_err());
    }
}
