//! Vapour–liquid equilibrium of a binary mixture: `y(x)` and `dy/dx` of the light component.
//!
//! Two models:
//! * constant relative volatility, `y = a x / (1 + (a - 1) x)`;
//! * modified Raoult's law, `y P = x g1(x) P1sat(T)`, with Van Laar activity coefficients and
//!   Antoine vapour pressures, `T` the bubble point `x g1 P1sat(T) + (1 - x) g2 P2sat(T) = P`
//!   found by a safeguarded Newton iteration on `ln S(T) - ln P` (bisection fallback).

use crate::error::{Error, Result};

const LN10: f64 = std::f64::consts::LN_10;

/// Antoine equation `log10 P = a - b / (c + T)`; `P` and `T` in the units the constants were
/// fitted in (the total pressure of [`Vle::ModifiedRaoult`] must use the same pressure unit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Antoine {
    pub a: f64,
    pub b: f64,
    pub c: f64,
}

impl Antoine {
    /// `(ln Psat, d ln Psat / dT)` at `t`.
    #[inline]
    fn ln_psat(&self, t: f64) -> (f64, f64) {
        let s = self.c + t;
        (LN10 * (self.a - self.b / s), LN10 * self.b / (s * s))
    }

    /// Boiling temperature at pressure `p`.
    pub fn boiling_point(&self, p: f64) -> f64 {
        self.b / (self.a - p.log10()) - self.c
    }
}

/// Van Laar activity model, `ln g1 = a12 (a21 (1-x) / D)^2`, `ln g2 = a21 (a12 x / D)^2`,
/// `D = a12 x + a21 (1 - x)` (the paper's eq. (26) prints `(1-x)` in `ln g2`: a slip).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VanLaar {
    pub a12: f64,
    pub a21: f64,
}

impl VanLaar {
    /// `(ln g1, ln g2, d ln g1/dx, d ln g2/dx)`.
    #[inline]
    fn eval(&self, x: f64) -> (f64, f64, f64, f64) {
        let (a12, a21) = (self.a12, self.a21);
        if a12 == 0.0 && a21 == 0.0 {
            return (0.0, 0.0, 0.0, 0.0);
        }
        let den = a12 * x + a21 * (1.0 - x);
        let s = a21 * (1.0 - x) / den;
        let t = a12 * x / den;
        let q = a12 * a21 / (den * den);
        (a12 * s * s, a21 * t * t, -2.0 * a12 * s * q, 2.0 * a21 * t * q)
    }
}

/// One VLE model of a binary mixture.
#[derive(Debug, Clone, PartialEq)]
pub enum Vle {
    ConstantVolatility { alpha: f64 },
    ModifiedRaoult { light: Antoine, heavy: Antoine, activity: VanLaar, pressure: f64 },
}

/// The value of the VLE at one liquid composition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VlePoint {
    /// Vapour mole fraction of the light component.
    pub y: f64,
    /// `dy/dx` along the equilibrium curve (the bubble point moves with `x`).
    pub dydx: f64,
    /// Bubble-point temperature (NaN for constant volatility, which has none).
    pub temperature: f64,
    /// `dT/dx` of the bubble point (NaN for constant volatility): lets a caller predict the next
    /// bubble point from a small change of `x`, which saves Newton iterations.
    pub dtdx: f64,
}

impl Vle {
    /// Ethanol (light) – water at 1 atm: Van Laar A12 = 1.6798, A21 = 0.9227, Antoine constants in
    /// mmHg and degC (the same preset, with its sources, as `puio.ethanol_water()` in Python).
    pub fn ethanol_water() -> Vle {
        Vle::ModifiedRaoult {
            light: Antoine { a: 8.20417, b: 1642.89, c: 230.300 },
            heavy: Antoine { a: 8.07131, b: 1730.63, c: 233.426 },
            activity: VanLaar { a12: 1.6798, a21: 0.9227 },
            pressure: 760.0,
        }
    }

    /// Validates the constants.
    pub fn check(&self) -> Result<()> {
        match self {
            Vle::ConstantVolatility { alpha } => {
                if !(alpha.is_finite() && *alpha > 1.0) {
                    return Err(Error::invalid(
                        "alpha",
                        format!("a finite relative volatility > 1, got {alpha}"),
                    ));
                }
            }
            Vle::ModifiedRaoult { light, heavy, activity, pressure } => {
                for (name, an) in [("light", light), ("heavy", heavy)] {
                    if !(an.a.is_finite() && an.b.is_finite() && an.c.is_finite() && an.b > 0.0) {
                        return Err(Error::invalid(
                            format!("{name} Antoine constants"),
                            format!("finite (a, b, c) with b > 0, got ({}, {}, {})", an.a, an.b, an.c),
                        ));
                    }
                }
                let (a12, a21) = (activity.a12, activity.a21);
                let ideal = a12 == 0.0 && a21 == 0.0;
                if !(a12.is_finite() && a21.is_finite() && (ideal || a12 * a21 > 0.0)) {
                    return Err(Error::invalid(
                        "Van Laar constants",
                        format!("finite a12, a21 of the same sign (or both 0), got ({a12}, {a21})"),
                    ));
                }
                if !(pressure.is_finite() && *pressure > 0.0) {
                    return Err(Error::invalid("pressure", format!("a finite pressure > 0, got {pressure}")));
                }
                if light.boiling_point(*pressure) >= heavy.boiling_point(*pressure) {
                    return Err(Error::invalid(
                        "light/heavy",
                        "the light component to boil below the heavy one at the given pressure",
                    ));
                }
            }
        }
        Ok(())
    }

    /// Whether evaluation solves for a bubble point (and so benefits from a temperature guess).
    pub fn has_temperature(&self) -> bool {
        matches!(self, Vle::ModifiedRaoult { .. })
    }

    /// An upper bound of the equilibrium curve's curvature `|d2y/dx2|` over [0, 1]: with constant
    /// volatility exactly `2 alpha (alpha - 1)` (at `x = 0`); otherwise twice the largest
    /// difference quotient of `dy/dx` on a grid of 2000 intervals (the curve is smooth, so its
    /// largest curvature is within a few per cent of the grid's). `NaN` when a bubble point of
    /// the grid does not converge.
    pub fn curvature_bound(&self) -> f64 {
        match *self {
            Vle::ConstantVolatility { alpha } => 2.0 * alpha * (alpha - 1.0),
            Vle::ModifiedRaoult { .. } => {
                let m = 2000;
                let (mut t, mut prev, mut bound) = (f64::NAN, f64::NAN, 0.0f64);
                for i in 0..=m {
                    let Ok(pt) = self.eval(i as f64 / m as f64, t) else {
                        return f64::NAN;
                    };
                    if i > 0 {
                        bound = bound.max((pt.dydx - prev).abs() * m as f64);
                    }
                    (t, prev) = (pt.temperature, pt.dydx);
                }
                2.0 * bound
            }
        }
    }

    /// Evaluates the VLE at `x` in [0, 1]. `t_guess` (a previous bubble point, or NaN) warm-starts
    /// the bubble-point iteration.
    #[inline]
    pub fn eval(&self, x: f64, t_guess: f64) -> Result<VlePoint> {
        match *self {
            Vle::ConstantVolatility { alpha } => {
                if !(0.0..=1.0).contains(&x) {
                    return Err(Error::invalid("x", format!("a mole fraction in [0, 1], got {x}")));
                }
                let den = 1.0 + (alpha - 1.0) * x;
                Ok(VlePoint {
                    y: alpha * x / den,
                    dydx: alpha / (den * den),
                    temperature: f64::NAN,
                    dtdx: f64::NAN,
                })
            }
            Vle::ModifiedRaoult { light, heavy, activity, pressure } => {
                raoult(x, t_guess, &light, &heavy, &activity, pressure)
            }
        }
    }
}

#[inline]
fn raoult(x: f64, t_guess: f64, l: &Antoine, h: &Antoine, act: &VanLaar, p: f64) -> Result<VlePoint> {
    if !(0.0..=1.0).contains(&x) {
        return Err(Error::invalid("x", format!("a mole fraction in [0, 1], got {x}")));
    }
    let (lng1, lng2, dlng1, dlng2) = act.eval(x);
    let lnp = p.ln();
    // phi(T) = ln(S / P), S = x q1 + (1 - x) q2 with q_i = g_i Psat_i(T) = exp(ln g_i + ln Psat_i)
    // (one exponential per component), increasing in T wherever T > -c of both components. From a
    // warm start (a previous or predicted bubble point) phi = S / P - 1 is used instead: the same
    // root and the same Newton step to first order, without the logarithm.
    // Returns (phi, dphi/dT, q1, q2, dlnPsat1/dT, dlnPsat2/dT).
    let warm = t_guess.is_finite();
    let phi = |t: f64| {
        let (lp1, d1) = l.ln_psat(t);
        let (lp2, d2) = h.ln_psat(t);
        let (q1, q2) = ((lng1 + lp1).exp(), (lng2 + lp2).exp());
        let (s1, s2) = (x * q1, (1.0 - x) * q2);
        let s = s1 + s2;
        let st = s1 * d1 + s2 * d2;
        if warm {
            (s / p - 1.0, st / p, q1, q2, d1, d2)
        } else {
            (s.ln() - lnp, st / s, q1, q2, d1, d2)
        }
    };
    let t_min = (-l.c).max(-h.c);
    let mut t = if t_guess.is_finite() && t_guess > t_min {
        t_guess
    } else {
        x * l.boiling_point(p) + (1.0 - x) * h.boiling_point(p)
    };
    let (mut lo, mut hi) = (t_min, f64::INFINITY);
    // The values of phi at the returned t (kept, so that convergence costs no extra evaluation).
    let mut at_t = None;
    for _ in 0..200 {
        let v = phi(t);
        let (f, df) = (v.0, v.1);
        if f.is_nan() {
            break;
        }
        if f < 0.0 {
            lo = lo.max(t);
        } else {
            hi = hi.min(t);
        }
        if f.abs() < 1e-14 {
            at_t = Some(v);
            break;
        }
        let mut tn = t - f / df;
        if !(tn > lo && tn < hi && tn.is_finite()) {
            // Newton left the bracket: bisect it (or expand it while the upper end is unknown).
            tn = if hi.is_finite() { 0.5 * (lo + hi) } else { t + (t - lo).max(1.0) };
        }
        let step = tn - t;
        if step.abs() <= 1e-6 {
            // A correction this small leaves an error of about |step|^2 * |phi''/ 2 phi'| (below
            // 1e-13 K here): take it, and move P1, P2 to tn by their Taylor series instead of two
            // more exponentials (exp(a) with |a| < 1e-6 to four terms is exact to round-off).
            let (a1, a2) = (v.4 * step, v.5 * step);
            let e = |a: f64| 1.0 + a * (1.0 + a * (0.5 + a / 6.0));
            let (d1, d2) = (l.ln_psat(tn).1, h.ln_psat(tn).1);
            t = tn;
            at_t = Some((0.0, 0.0, v.2 * e(a1), v.3 * e(a2), d1, d2));
            break;
        }
        t = tn;
    }
    let Some((_, _, pp1, pp2, d1, d2)) = at_t else {
        return Err(Error::NoConvergence {
            what: "bubble-point iteration".into(),
            detail: format!("x = {x}, last T = {t}, bracket [{lo}, {hi}]"),
        });
    };
    let (s1, s2) = (x * pp1, (1.0 - x) * pp2);
    // Implicit differentiation of S(x, T) = P: dT/dx = -S_x / S_T.
    let s_x = pp1 * (1.0 + x * dlng1) - pp2 * (1.0 - (1.0 - x) * dlng2);
    let s_t = s1 * d1 + s2 * d2;
    let dtdx = -s_x / s_t;
    // y = s1 / S, so that y is exactly in [0, 1] (S = P to round-off at convergence).
    let y = s1 / (s1 + s2);
    let dydx = (pp1 * (1.0 + x * dlng1) + x * pp1 * d1 * dtdx) / p;
    Ok(VlePoint { y, dydx, temperature: t, dtdx })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_volatility_derivative_matches_finite_difference() {
        let v = Vle::ConstantVolatility { alpha: 2.5 };
        for i in 0..=20 {
            let x = i as f64 / 20.0;
            let h = 1e-6;
            let p = v.eval(x, f64::NAN).unwrap();
            let fd = (v.eval((x + h).min(1.0), f64::NAN).unwrap().y
                - v.eval((x - h).max(0.0), f64::NAN).unwrap().y)
                / ((x + h).min(1.0) - (x - h).max(0.0));
            assert!((p.dydx - fd).abs() < 1e-5, "x={x}: {} vs {fd}", p.dydx);
        }
    }

    #[test]
    fn bubble_point_converges_on_all_of_0_1_and_satisfies_the_equation() {
        let v = Vle::ethanol_water();
        let Vle::ModifiedRaoult { light, heavy, activity, pressure } = v.clone() else { unreachable!() };
        for i in 0..=1000 {
            let x = i as f64 / 1000.0;
            for guess in [f64::NAN, -200.0, 20.0, 500.0] {
                let p = v.eval(x, guess).unwrap();
                let (l1, l2, _, _) = activity.eval(x);
                let s = x * l1.exp() * light.ln_psat(p.temperature).0.exp()
                    + (1.0 - x) * l2.exp() * heavy.ln_psat(p.temperature).0.exp();
                assert!((s / pressure - 1.0).abs() < 1e-12, "x={x} guess={guess}");
                assert!((0.0..=1.0).contains(&p.y));
            }
        }
        // Pure components boil at their Antoine boiling points.
        assert!((v.eval(0.0, f64::NAN).unwrap().temperature - heavy.boiling_point(760.0)).abs() < 1e-9);
        assert!((v.eval(1.0, f64::NAN).unwrap().temperature - light.boiling_point(760.0)).abs() < 1e-9);
    }

    #[test]
    fn the_curvature_bound_holds_on_a_finer_grid() {
        // second differences of y on a grid ten times finer than the bound's own
        for v in [
            Vle::ConstantVolatility { alpha: 1.5 },
            Vle::ConstantVolatility { alpha: 4.0 },
            Vle::ethanol_water(),
        ] {
            let bound = v.curvature_bound();
            assert!(bound.is_finite() && bound > 0.0, "{v:?}: {bound}");
            let (m, mut t, mut largest) = (20000, f64::NAN, 0.0f64);
            let mut y = Vec::with_capacity(m + 1);
            for i in 0..=m {
                let pt = v.eval(i as f64 / m as f64, t).unwrap();
                t = pt.temperature;
                y.push(pt.y);
            }
            for i in 1..m {
                largest = largest.max(((y[i + 1] - 2.0 * y[i] + y[i - 1]) * (m * m) as f64).abs());
            }
            assert!(largest <= bound, "{v:?}: |y''| reaches {largest}, bound {bound}");
            assert!(largest > 0.3 * bound, "{v:?}: bound {bound} far above |y''| {largest}");
        }
    }

    #[test]
    fn raoult_derivative_matches_finite_difference() {
        let v = Vle::ethanol_water();
        for i in 1..100 {
            let x = i as f64 / 100.0;
            let h = 1e-6;
            let fd = (v.eval(x + h, f64::NAN).unwrap().y - v.eval(x - h, f64::NAN).unwrap().y) / (2.0 * h);
            let p = v.eval(x, f64::NAN).unwrap();
            assert!((p.dydx - fd).abs() < 1e-6 * (1.0 + fd.abs()), "x={x}: {} vs {fd}", p.dydx);
        }
    }

    #[test]
    fn bad_constants_are_rejected() {
        assert!(Vle::ConstantVolatility { alpha: 1.0 }.check().is_err());
        assert!(Vle::ConstantVolatility { alpha: f64::NAN }.check().is_err());
        let Vle::ModifiedRaoult { light, heavy, .. } = Vle::ethanol_water() else { unreachable!() };
        let bad =
            Vle::ModifiedRaoult { light, heavy, activity: VanLaar { a12: 1.0, a21: -1.0 }, pressure: 760.0 };
        assert!(bad.check().is_err());
        let swapped = Vle::ModifiedRaoult {
            light: heavy,
            heavy: light,
            activity: VanLaar { a12: 1.0, a21: 1.0 },
            pressure: 760.0,
        };
        assert!(swapped.check().is_err());
        assert!(Vle::ethanol_water().eval(1.5, f64::NAN).is_err());
    }
}
