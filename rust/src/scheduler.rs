//! Scheduling weights as data: multilinear interpolation over a tensor grid of operating points,
//! driven by signals the loop has (entries of `u` or `y`, or of a nonlinear observer's estimate
//! `dhat` of its unknown inputs). Mirrors `puio.MultilinearScheduler`.

use nalgebra::DMatrix;

use crate::error::{Error, Result};

/// Largest number of scheduling variables (2^q grid corners are visited per evaluation).
pub const MAX_VARIABLES: usize = 12;

/// Which signal a scheduling variable follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// The known input.
    U,
    /// The measurement.
    Y,
    /// An observer's estimate of its unknown inputs (`dhat`, clipped to its range): the gains of a
    /// nonlinear observer follow the operating point it estimates (only its own estimate has it).
    D,
}

/// `rho_j = offset_j + signal_j`; weights are the multilinear interpolation weights of the grid
/// cell that holds `rho` (clipped to the grid), mapped to vertices by `vertex_of_grid`.
#[derive(Debug, Clone, PartialEq)]
pub struct Scheduler {
    axes: Vec<Vec<f64>>,
    vertex_of_grid: Vec<usize>,
    signals: Vec<(Source, usize)>,
    offset: Vec<f64>,
}

impl Scheduler {
    /// `axes[j]`: strictly increasing grid values of variable `j`; `vertex_of_grid[g]`: the vertex
    /// at flat grid index `g` (C order, last axis fastest), a permutation of `0..J`.
    pub fn new(
        axes: Vec<Vec<f64>>,
        vertex_of_grid: Vec<usize>,
        signals: Vec<(Source, usize)>,
        offset: Vec<f64>,
    ) -> Result<Self> {
        let q = axes.len();
        if q > MAX_VARIABLES {
            return Err(Error::invalid("scheduler", format!("at most {MAX_VARIABLES} scheduling variables")));
        }
        if signals.len() != q || offset.len() != q {
            return Err(Error::invalid("scheduler", "one signal and one offset per grid axis"));
        }
        for (j, a) in axes.iter().enumerate() {
            if a.is_empty() || a.iter().any(|v| !v.is_finite()) || a.windows(2).any(|w| w[1] <= w[0]) {
                return Err(Error::invalid(
                    "scheduler",
                    format!("axis {j}: finite, strictly increasing values"),
                ));
            }
        }
        crate::error::check_finite("scheduler offset", &offset)?;
        let size: usize = axes.iter().map(Vec::len).product();
        let mut seen = vec![false; size];
        if vertex_of_grid.len() != size {
            return Err(Error::invalid("scheduler", format!("{size} grid vertices")));
        }
        for &v in &vertex_of_grid {
            if v >= size || seen[v] {
                return Err(Error::invalid("scheduler", "vertex_of_grid: a permutation of the vertices"));
            }
            seen[v] = true;
        }
        Ok(Scheduler { axes, vertex_of_grid, signals, offset })
    }

    /// The trivial scheduler of a single model: weight 1.
    pub fn single() -> Self {
        Scheduler { axes: vec![], vertex_of_grid: vec![0], signals: vec![], offset: vec![] }
    }

    pub fn n_vertices(&self) -> usize {
        self.vertex_of_grid.len()
    }

    pub fn signals(&self) -> &[(Source, usize)] {
        &self.signals
    }

    /// The grid values of each variable.
    pub fn axes(&self) -> &[Vec<f64>] {
        &self.axes
    }

    /// The offsets added to the signals.
    pub fn offset(&self) -> &[f64] {
        &self.offset
    }

    /// Checks that the signals exist in `u` (width `nu`), `y` (width `ny`) and `dhat` (width `nd`;
    /// 0 where the user of the weights has no estimate to give).
    pub fn check_signals(&self, nu: usize, ny: usize, nd: usize) -> Result<()> {
        for &(s, i) in &self.signals {
            let (w, name) = match s {
                Source::U => (nu, "u"),
                Source::Y => (ny, "y"),
                Source::D => (nd, "dhat"),
            };
            if s == Source::D && nd == 0 {
                return Err(Error::invalid(
                    "scheduler",
                    format!(
                        "signals of u or y here (it follows dhat[{i}], an unknown-input estimate: only a \
                         nonlinear observer's gains may)"
                    ),
                ));
            }
            if i >= w {
                return Err(Error::invalid(
                    "scheduler",
                    format!("follows {name}[{i}] but {name} has {w} entries"),
                ));
            }
        }
        Ok(())
    }

    /// Writes the weights (`n_vertices` values, >= 0, summing to 1) for the signals `u`, `y`,
    /// `dhat`. No allocation; the signals must have been checked with [`Scheduler::check_signals`].
    #[inline]
    pub fn weights(&self, u: &[f64], y: &[f64], dhat: &[f64], w: &mut [f64]) {
        let q = self.axes.len();
        if q == 0 {
            w[0] = 1.0;
            return;
        }
        let mut lo = [0usize; MAX_VARIABLES];
        let mut frac = [0.0f64; MAX_VARIABLES];
        for j in 0..q {
            let a = &self.axes[j];
            let (src, i) = self.signals[j];
            let s = match src {
                Source::U => u[i],
                Source::Y => y[i],
                Source::D => dhat[i],
            };
            if a.len() == 1 {
                continue;
            }
            let v = (s + self.offset[j]).clamp(a[0], a[a.len() - 1]);
            // the cell [a[c], a[c + 1]] holding v (the last cell at the upper end)
            let c = a.partition_point(|&g| g <= v).saturating_sub(1).min(a.len() - 2);
            lo[j] = c;
            frac[j] = (v - a[c]) / (a[c + 1] - a[c]);
        }
        w.fill(0.0);
        'corner: for corner in 0..(1usize << q) {
            let mut weight = 1.0;
            let mut flat = 0;
            for j in 0..q {
                let bit = (corner >> j) & 1;
                let n_j = self.axes[j].len();
                if bit == 1 && n_j == 1 {
                    continue 'corner;
                }
                weight *= if bit == 1 { frac[j] } else { 1.0 - frac[j] };
                flat = flat * n_j + lo[j] + bit;
            }
            w[self.vertex_of_grid[flat]] += weight;
        }
    }
}

/// The weights of a scheduler kept while its inputs are the same: a schedule on `u` only is
/// recomputed when `u` changes (it is held over a step, so the four RK4 stages share one
/// computation: callgrind had the weights at a quarter of the paper's plant + observer step); a
/// schedule on `y` or `dhat` at every call.
#[derive(Debug, Clone)]
pub struct HeldWeights {
    on_u: bool,
    u: Vec<f64>,
    valid: bool,
}

impl HeldWeights {
    pub fn new(sched: &Scheduler) -> Self {
        HeldWeights {
            on_u: sched.signals().iter().all(|(src, _)| *src == Source::U),
            u: Vec::new(),
            valid: false,
        }
    }
    /// The weights of `sched` at `u`, `y`, `dhat` into `w` (left as they are when `u` is the last
    /// call's and the schedule is on `u` only). Returns whether they were computed afresh (`u`
    /// changed, or the schedule is on `y` or `dhat`): when not, `u` and `w` are the last call's.
    #[inline]
    pub fn weights(&mut self, sched: &Scheduler, u: &[f64], y: &[f64], dhat: &[f64], w: &mut [f64]) -> bool {
        if self.on_u && self.valid && self.u == u {
            return false;
        }
        sched.weights(u, y, dhat, w);
        self.u.clear();
        self.u.extend_from_slice(u);
        self.valid = true;
        true
    }
}

/// `out = sum_i w_i stack_i`, skipping zero weights: the blend of per-vertex matrices, over their
/// contiguous storage (the first term written, not added to zeros: nalgebra's `fill` and
/// `zip_apply` iterate element by element and cost more than the products).
#[inline]
pub fn blend(out: &mut DMatrix<f64>, stack: &[DMatrix<f64>], w: &[f64]) {
    let out = out.as_mut_slice();
    let mut first = true;
    for (m, &wi) in stack.iter().zip(w) {
        if wi == 0.0 {
            continue;
        }
        let m = m.as_slice();
        if first {
            for (o, a) in out.iter_mut().zip(m) {
                *o = wi * a;
            }
            first = false;
        } else {
            for (o, a) in out.iter_mut().zip(m) {
                *o += wi * a;
            }
        }
    }
    if first {
        out.fill(0.0);
    }
}

/// The weights a blend was made for: blends are redone only when the weights change (a scheduler on
/// `u` holds them over a step, so the four RK4 stages share one blend).
#[derive(Debug, Clone)]
pub struct BlendKey {
    key: Vec<f64>,
    valid: bool,
}

impl BlendKey {
    pub fn new(len: usize) -> Self {
        BlendKey { key: vec![0.0; len], valid: false }
    }
    /// Whether `w` differs from the weights of the last blend; if so, `w` becomes the key.
    #[inline]
    pub fn changed(&mut self, w: &[f64]) -> bool {
        if self.valid && self.key == w {
            return false;
        }
        self.key.copy_from_slice(w);
        self.valid = true;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn held_weights_equal_fresh_ones_for_schedules_on_u_and_on_y() {
        let on_u = Scheduler::new(
            vec![vec![0.0, 1.0], vec![0.0, 1.0]],
            vec![0, 3, 1, 2],
            vec![(Source::U, 0), (Source::U, 1)],
            vec![0.0, 0.0],
        )
        .unwrap();
        let on_y = Scheduler::new(vec![vec![0.0, 1.0]], vec![0, 1], vec![(Source::Y, 0)], vec![0.0]).unwrap();
        let inputs = [([0.25, 0.5], [0.1]), ([0.25, 0.5], [0.9]), ([0.7, 0.2], [0.9]), ([0.7, 0.2], [0.3])];
        for sched in [on_u, on_y] {
            let mut held = HeldWeights::new(&sched);
            let mut w = vec![0.0; sched.n_vertices()];
            for (u, y) in inputs {
                held.weights(&sched, &u, &y, &[], &mut w);
                let mut fresh = vec![0.0; sched.n_vertices()];
                sched.weights(&u, &y, &[], &mut fresh);
                assert_eq!(w, fresh, "u {u:?}, y {y:?}");
            }
        }
    }

    #[test]
    fn bilinear_weights_interpolate_the_corners() {
        // vertices listed as (0,0), (1,0), (1,1), (0,1): grid index = 2 * i_x + i_y
        let s = Scheduler::new(
            vec![vec![0.0, 1.0], vec![0.0, 1.0]],
            vec![0, 3, 1, 2],
            vec![(Source::U, 0), (Source::U, 1)],
            vec![0.0, 0.0],
        )
        .unwrap();
        let mut w = [0.0; 4];
        s.weights(&[0.25, 0.5], &[], &[], &mut w);
        let want = [0.375, 0.125, 0.125, 0.375];
        for (a, b) in w.iter().zip(want) {
            assert!((a - b).abs() < 1e-15);
        }
        // clipped outside the box: the nearest corner gets everything
        s.weights(&[2.0, 2.0], &[], &[], &mut w);
        assert_eq!(w, [0.0, 0.0, 1.0, 0.0]);
        assert!(Scheduler::new(vec![vec![1.0, 0.0]], vec![0, 1], vec![(Source::U, 0)], vec![0.0]).is_err());
        assert!(Scheduler::new(vec![vec![0.0, 1.0]], vec![0, 0], vec![(Source::U, 0)], vec![0.0]).is_err());
        assert!(s.check_signals(1, 0, 0).is_err());
    }

    #[test]
    fn a_schedule_on_dhat_follows_the_estimate_and_only_where_one_is_given() {
        // u[0] on the first axis, dhat[1] on the second; vertices in grid order
        let s = Scheduler::new(
            vec![vec![0.0, 1.0], vec![0.1, 0.3]],
            vec![0, 1, 2, 3],
            vec![(Source::U, 0), (Source::D, 1)],
            vec![0.0, 0.0],
        )
        .unwrap();
        assert!(s.check_signals(1, 0, 2).is_ok());
        assert!(s.check_signals(1, 5, 0).unwrap_err().to_string().contains("nonlinear observer"));
        assert!(s.check_signals(1, 0, 1).is_err());
        let mut w = [0.0; 4];
        s.weights(&[0.25], &[], &[9.0, 0.15], &mut w);
        let want = [0.75 * 0.75, 0.75 * 0.25, 0.25 * 0.75, 0.25 * 0.25];
        for (a, b) in w.iter().zip(want) {
            assert!((a - b).abs() < 1e-15, "{w:?}");
        }
        // held weights are recomputed at every call when they follow dhat
        let mut held = HeldWeights::new(&s);
        held.weights(&s, &[0.25], &[], &[0.0, 0.1], &mut w);
        assert!(held.weights(&s, &[0.25], &[], &[0.0, 0.3], &mut w));
        assert_eq!(w, [0.0, 0.75, 0.0, 0.25]);
    }
}
