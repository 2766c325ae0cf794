//! The value of a scheduled unknown input that a nonlinear observer's estimated profile stands
//! for ([`ProfileSchedule`]): the scheduling signal of gains that follow the profile, not `dhat`.

/// The value of one scheduled unknown input that the estimated profile stands for: the point of
/// the polyline through the nodes' steady states (one per node along that input) nearest the
/// estimate `xhat` (Euclidean, in the observer's states), mapped linearly onto the nodes' values.
///
/// A column whose profile lags its feed by hundreds of minutes (a front crossing the sensors) is
/// rarely at the steady state of its current `zF`: its Jacobians, and the gains designed at them,
/// are those of the steady state its profile looks like. `J` nodes of `n` states: `O(J n)` per call.
#[derive(Debug, Clone)]
pub struct ProfileSchedule {
    /// The entry of `dhat` it stands in for.
    pub(crate) entry: usize,
    values: Vec<f64>,
    /// Row-major, one row of `n` states per node.
    states: Vec<f64>,
    /// `|s_(j+1) - s_j|^2` per segment.
    lengths: Vec<f64>,
    n: usize,
}

impl ProfileSchedule {
    /// `values` increasing, at least two (a scheduler's axis); `states` row-major, `values.len()`
    /// rows of `n` (checked by [`crate::nonlinear::NonlinearObserver::follow_profile`], the way to
    /// build one).
    pub(crate) fn new(entry: usize, values: Vec<f64>, states: Vec<f64>, n: usize) -> Self {
        let lengths = (0..values.len() - 1)
            .map(|j| (0..n).map(|i| (states[(j + 1) * n + i] - states[j * n + i]).powi(2)).sum())
            .collect();
        ProfileSchedule { entry, values, states, lengths, n }
    }

    /// The nodes' value at the point of the polyline nearest `x`.
    #[inline]
    pub fn value(&self, x: &[f64]) -> f64 {
        self.nearest(x).1
    }

    /// `(squared distance, value)` of the point of the polyline nearest `x`: per segment
    /// `a + t (b - a)`, one pass for `|x - a|^2` and `(x - a).(b - a)`, the distance
    /// `|x - a|^2 - 2 t ax + t^2 |b - a|^2`.
    pub fn nearest(&self, x: &[f64]) -> (f64, f64) {
        let n = self.n;
        // NaN when no distance compares (a NaN in `x`): the scheduler then clips it to the grid's end,
        // and the observer's state check refuses the non-finite estimate
        let mut best = (f64::INFINITY, f64::NAN);
        for (j, &ab) in self.lengths.iter().enumerate() {
            let (a, b) = (&self.states[j * n..(j + 1) * n], &self.states[(j + 1) * n..(j + 2) * n]);
            let (mut xa, mut ax) = (0.0, 0.0);
            for ((ai, bi), xi) in a.iter().zip(b).zip(x) {
                let r = xi - ai;
                xa += r * r;
                ax += r * (bi - ai);
            }
            let t = if ab > 0.0 { (ax / ab).clamp(0.0, 1.0) } else { 0.0 };
            let dist = xa - 2.0 * t * ax + t * t * ab;
            if dist < best.0 {
                best = (dist, self.values[j] + t * (self.values[j + 1] - self.values[j]));
            }
        }
        best
    }
}
