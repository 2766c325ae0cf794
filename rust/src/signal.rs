//! Inputs and measurements sampled on the step grid of a run, held per step (zero-order hold).

use crate::error::{Error, Result};

/// A signal sampled on the step grid: `rows x width`, row-major; one row means constant.
#[derive(Debug, Clone, PartialEq)]
pub struct Signal {
    data: Vec<f64>,
    width: usize,
    /// `data.len() / width`, at least 1 (kept: [`Signal::at`] runs at every RK4 stage).
    rows: usize,
}

impl Signal {
    pub fn new(arg: &str, data: Vec<f64>, width: usize) -> Result<Self> {
        if width == 0 || data.is_empty() || data.len() % width != 0 {
            return Err(Error::invalid(arg, format!("rows of {width} values")));
        }
        crate::error::check_finite(arg, &data)?;
        let rows = data.len() / width;
        Ok(Signal { data, width, rows })
    }
    pub fn constant(v: &[f64]) -> Self {
        Signal { data: v.to_vec(), width: v.len(), rows: 1 }
    }
    /// Number of rows (1 for a signal of no columns, which holds the empty value).
    pub fn rows(&self) -> usize {
        self.rows
    }
    pub fn width(&self) -> usize {
        self.width
    }
    /// The largest magnitude of its values (0 for an empty signal).
    pub fn max_abs(&self) -> f64 {
        self.data.iter().fold(0.0, |m: f64, v| m.max(v.abs()))
    }
    /// The value held during step `step` (the last row past the end).
    #[inline]
    pub fn at(&self, step: usize) -> &[f64] {
        let r = step.min(self.rows - 1);
        &self.data[r * self.width..(r + 1) * self.width]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_signal_is_rows_of_finite_values_held_past_its_end() {
        assert!(Signal::new("u", vec![1.0, 2.0, 3.0], 2).is_err());
        assert!(Signal::new("u", vec![1.0, f64::NAN], 2).is_err());
        let s = Signal::new("u", vec![1.0, 2.0, 3.0, -4.0], 2).unwrap();
        assert_eq!((s.rows(), s.width(), s.max_abs()), (2, 2, 4.0));
        assert_eq!(s.at(0), &[1.0, 2.0]);
        assert_eq!(s.at(7), &[3.0, -4.0]);
        assert_eq!(Signal::constant(&[]).rows(), 1);
    }
}
