//! Gain-scheduled state-space predictor: the time-variant form of Appendix D
//! (Eq. (D.6): `x(t + t_d) = e^{A(t) t_d} x(t) + Psi(t) B(t) u(t)`) made a
//! runtime kind by tabulating the five-coefficient predictor of Eqs.
//! (4.42)/(4.43) over a scheduling variable `s` (dynamic pressure, airspeed,
//! flap setting, ...) and interpolating per frame.
//!
//! The report evaluates Eq. (D.6) with A(t), B(t) known each frame, which
//! needs a matrix exponential per frame and a model per frame. A simulator
//! knows its flight condition, not A(t); so the design (Python,
//! `delaycomp.scheduled`) linearises the vehicle at breakpoints `s_0 < s_1 <
//! ... < s_{N-1}`, designs the reference-model predictor at each (Phi, Psi B
//! and the state map reduced to c0..c4 and the integral weights), and this
//! kind interpolates the rows linearly in `s`:
//!
//! ```text
//! i: s_i <= s(k) < s_{i+1},  t = (s(k) - s_i) / (s_{i+1} - s_i)
//! c(k) = (1 - t) c_i + t c_{i+1}          (also w_u, w_y)
//! g(k) = w_u(k) u(k) + w_y(k) y(k)
//! I(0) = integral_init,  I(k) = a I(k-1) + T/2 [g(k) + g(k-1)]
//! y_p(k) = c(k) . [y, y', y'', u, I](k)
//! ```
//!
//! Outside the table, `s` is clamped to `[s_0, s_{N-1}]` (the end rows hold:
//! extrapolating a linearisation is not safer than holding it). At a
//! breakpoint the row is used exactly (`(1 - 0) c_i + 0 c_{i+1} = c_i`), so
//! with a constant `s = s_i` the kind equals `state_space_coeff` with row i,
//! bit for bit. The integral accumulates `g` with the weights of each frame:
//! for the observable form, `x4 = integral(b0 u - a0 y)` with b0, a0 of the
//! current condition.
//!
//! Inputs `y, dy, ddy, u, s`: the fifth input channel carries the scheduling
//! variable. Table size: 2..=[`MAX_POINTS`] breakpoints, held inline (the
//! stage is boxed once at construction; nothing allocates per frame).
//!
//! # Non-finite and implausible samples, and recovery
//! The input guard of [`crate::filter`] holds any non-finite input (or one
//! beyond `max_abs`), the scheduling variable included, at its last accepted
//! value (0 before the first, which the clamp maps into the table), and marks
//! the frame disturbed; as in [`crate::statespace`] the integral is frozen on
//! a disturbed frame and restarts at `integral_init` at the next clean one.
//! So after non-finite or rejected input the output equals a fresh filter fed
//! the same tail from the first clean frame on (0 frames). Finite garbage
//! within `max_abs` enters the integral as in `state_space_coeff` (forgotten
//! with `integral_leak_s`); a garbage `s` only picks a row of the table
//! (clamped), so it cannot make the coefficients grow.

// Negated comparisons (`!(x > y)`) are deliberate: they also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::error::{Error, Result};
use crate::statespace::{Integral, N_REGRESSORS};

/// Largest number of breakpoints of a schedule.
pub const MAX_POINTS: usize = 32;

/// Inputs of the scheduled kind: the state-space inputs and the scheduling variable.
pub const INPUTS: &[&str] = &["y", "dy", "ddy", "u", "s"];

/// `state_space_coeff` with c0..c4 and the integral weights tabulated over `s`.
#[derive(Debug, Clone)]
pub struct Scheduled {
    n: usize,
    s: [f64; MAX_POINTS],
    c: [[f64; N_REGRESSORS]; MAX_POINTS],
    w_u: [f64; MAX_POINTS],
    w_y: [f64; MAX_POINTS],
    /// Integrates g = w_u(k) u + w_y(k) y, fed as its `u` with weights (1, 0).
    integral: Integral,
    /// The coefficients of the last frame (for `coefficients()`).
    current: [f64; N_REGRESSORS],
    /// Segment of the last frame: the search starts there (flight conditions change slowly).
    seg: usize,
}

impl Scheduled {
    /// `schedule` strictly increasing finite breakpoints (2..=32), `c` one
    /// row of 5 finite weights per breakpoint, `w_u`, `w_y` one integral
    /// weight per breakpoint; `frame_s`, `init`, `leak_s` as for
    /// [`Integral`]. Errors name the JSON key.
    pub fn new(
        schedule: &[f64],
        c: &[Vec<f64>],
        w_u: &[f64],
        w_y: &[f64],
        frame_s: f64,
        init: f64,
        leak_s: Option<f64>,
    ) -> Result<Self> {
        let n = schedule.len();
        if !(2..=MAX_POINTS).contains(&n) {
            return Err(Error::param("schedule", format!("needs 2..={MAX_POINTS} breakpoints, got {n}")));
        }
        for (i, w) in schedule.windows(2).enumerate() {
            if !(w[1] > w[0]) {
                return Err(Error::param("schedule", format!("must be strictly increasing; element {} ({}) <= element {i} ({})", i + 1, w[1], w[0])));
            }
        }
        if let Some(i) = schedule.iter().position(|x| !x.is_finite()) {
            return Err(Error::param("schedule", format!("element {i} is not finite")));
        }
        if c.len() != n {
            return Err(Error::param("c", format!("needs one row per breakpoint ({n}), got {}", c.len())));
        }
        for (i, row) in c.iter().enumerate() {
            if row.len() != N_REGRESSORS {
                return Err(Error::param("c", format!("row {i} needs {N_REGRESSORS} coefficients c0..c4, got {}", row.len())));
            }
            if row.iter().any(|x| !x.is_finite()) {
                return Err(Error::param("c", format!("row {i} is not finite")));
            }
        }
        for (key, w) in [("integral_u_weight", w_u), ("integral_y_weight", w_y)] {
            if w.len() != n {
                return Err(Error::param(key, format!("needs one value per breakpoint ({n}), got {}", w.len())));
            }
            if let Some(i) = w.iter().position(|x| !x.is_finite()) {
                return Err(Error::param(key, format!("element {i} is not finite")));
            }
        }
        let mut integral = Integral::new(frame_s, 1.0, 0.0, init)?;
        if let Some(tau) = leak_s {
            integral = integral.with_leak(tau)?;
        }
        let mut f = Scheduled {
            n,
            s: [0.0; MAX_POINTS],
            c: [[0.0; N_REGRESSORS]; MAX_POINTS],
            w_u: [0.0; MAX_POINTS],
            w_y: [0.0; MAX_POINTS],
            integral,
            current: [0.0; N_REGRESSORS],
            seg: 0,
        };
        f.s[..n].copy_from_slice(schedule);
        for i in 0..n {
            f.c[i].copy_from_slice(&c[i]);
        }
        f.w_u[..n].copy_from_slice(w_u);
        f.w_y[..n].copy_from_slice(w_y);
        f.current = f.c[0];
        Ok(f)
    }

    /// Number of breakpoints.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Never empty (at least two breakpoints).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The breakpoints.
    pub fn schedule(&self) -> &[f64] {
        &self.s[..self.n]
    }

    /// The coefficients c0..c4 used at the last frame (row 0 before the first).
    pub fn coefficients(&self) -> &[f64] {
        &self.current
    }

    /// Segment i and weight t of `s`, clamped to the table (`s` finite:
    /// the input guard replaced anything else).
    #[inline]
    fn locate(&mut self, s: f64) -> (usize, f64) {
        let n = self.n;
        if !(s > self.s[0]) {
            self.seg = 0;
            return (0, 0.0);
        }
        if !(s < self.s[n - 1]) {
            self.seg = n - 2;
            return (n - 2, 1.0);
        }
        let mut i = self.seg.min(n - 2);
        while s < self.s[i] {
            i -= 1;
        }
        while s >= self.s[i + 1] {
            i += 1;
        }
        self.seg = i;
        (i, (s - self.s[i]) / (self.s[i + 1] - self.s[i]))
    }

    /// One frame.
    #[inline]
    pub fn step(&mut self, y: f64, dy: f64, ddy: f64, u: f64, s: f64) -> f64 {
        let (i, t) = self.locate(s);
        let r = 1.0 - t;
        for q in 0..N_REGRESSORS {
            self.current[q] = r * self.c[i][q] + t * self.c[i + 1][q];
        }
        let w_u = r * self.w_u[i] + t * self.w_u[i + 1];
        let w_y = r * self.w_y[i] + t * self.w_y[i + 1];
        let g = w_u * u + w_y * y;
        let integ = self.integral.step(0.0, g);
        crate::statespace::output(&self.current, y, dy, ddy, u, integ)
    }

    /// Forget the integral.
    pub fn reset(&mut self) {
        self.integral.reset();
        self.current = self.c[0];
        self.seg = 0;
    }

    /// See [`Integral::disturb`].
    pub fn disturb(&mut self) {
        self.integral.disturb();
    }
}

/// Build from a JSON design of kind `state_space_scheduled` (keys in [`crate::spec`]).
pub fn from_json(obj: &serde_json::Map<String, serde_json::Value>) -> Result<Scheduled> {
    use crate::spec::{get_f64, get_f64_or, get_matrix, get_vec};
    let schedule = get_vec(obj, "schedule")?;
    let n = schedule.len();
    let weights = |key: &str, default: f64| -> Result<Vec<f64>> {
        match obj.get(key) {
            None | Some(serde_json::Value::Null) => Ok(vec![default; n]),
            // One number for every breakpoint is accepted too.
            Some(v) if v.is_number() => Ok(vec![get_f64(obj, key)?; n]),
            Some(_) => get_vec(obj, key),
        }
    };
    let leak = match obj.get("integral_leak_s") {
        None | Some(serde_json::Value::Null) => None,
        Some(_) => Some(get_f64(obj, "integral_leak_s")?),
    };
    Scheduled::new(
        &schedule,
        &get_matrix(obj, "c")?,
        &weights("integral_u_weight", 1.0)?,
        &weights("integral_y_weight", 0.0)?,
        get_f64(obj, "frame_s")?,
        get_f64_or(obj, "integral_init", 0.0)?,
        leak,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::statespace::StateSpaceCoeff;

    fn table() -> Scheduled {
        let c = vec![vec![1.0, 0.2, 0.01, 0.003, 0.02], vec![0.9, 0.25, 0.02, 0.001, 0.05], vec![1.1, 0.15, 0.0, 0.002, 0.0]];
        Scheduled::new(&[100.0, 200.0, 400.0], &c, &[0.5, 1.0, 2.0], &[-0.1, 0.0, -0.3], 0.02, 0.0, None).unwrap()
    }

    #[test]
    fn interpolates_linearly_and_clamps() {
        let mut f = table();
        f.step(0.0, 0.0, 0.0, 0.0, 150.0);
        let want = [0.95, 0.225, 0.015, 0.002, 0.035];
        for q in 0..5 {
            assert!((f.coefficients()[q] - want[q]).abs() < 1e-15, "{q}");
        }
        f.step(0.0, 0.0, 0.0, 0.0, 1e6);
        assert_eq!(f.coefficients(), &[1.1, 0.15, 0.0, 0.002, 0.0]);
        f.step(0.0, 0.0, 0.0, 0.0, -5.0);
        assert_eq!(f.coefficients(), &[1.0, 0.2, 0.01, 0.003, 0.02]);
        f.step(0.0, 0.0, 0.0, 0.0, 300.0); // a jump across segments
        assert!((f.coefficients()[0] - 1.0).abs() < 1e-15);
        f.step(0.0, 0.0, 0.0, 0.0, 120.0); // and back
        assert!((f.coefficients()[0] - 0.98).abs() < 1e-15);
    }

    #[test]
    fn at_a_breakpoint_it_is_the_fixed_kind() {
        for (i, s) in [100.0, 200.0, 400.0].into_iter().enumerate() {
            let mut f = table();
            let row = f.c[i];
            let (wu, wy) = (f.w_u[i], f.w_y[i]);
            let mut fixed = StateSpaceCoeff::new(&row, Integral::new(0.02, wu, wy, 0.0).unwrap()).unwrap();
            for k in 0..200 {
                let t = k as f64 * 0.02;
                let x = [t.sin(), t.cos(), -t.sin(), (2.0 * t).cos()];
                assert_eq!(f.step(x[0], x[1], x[2], x[3], s), fixed.step(x[0], x[1], x[2], x[3]));
            }
        }
    }

    #[test]
    fn the_integral_uses_each_frames_weights() {
        let c = vec![vec![0.0, 0.0, 0.0, 0.0, 1.0], vec![0.0, 0.0, 0.0, 0.0, 1.0]];
        let mut f = Scheduled::new(&[0.0, 1.0], &c, &[1.0, 3.0], &[0.0, 0.0], 0.5, 0.0, None).unwrap();
        assert_eq!(f.step(0.0, 0.0, 0.0, 2.0, 0.0), 0.0); // g = 2, I(0) = init
        assert_eq!(f.step(0.0, 0.0, 0.0, 2.0, 1.0), 2.0); // g = 6: + 0.25 (2 + 6)
        assert_eq!(f.step(0.0, 0.0, 0.0, 2.0, 0.5), 4.5); // g = 4: + 0.25 (6 + 4)
    }

    #[test]
    fn validates_and_names_keys() {
        let c = vec![vec![0.0; 5], vec![0.0; 5]];
        let e = |r: Result<Scheduled>| r.unwrap_err().to_string();
        assert!(e(Scheduled::new(&[0.0], &c[..1], &[1.0], &[0.0], 0.1, 0.0, None)).contains("'schedule'"));
        assert!(e(Scheduled::new(&[1.0, 1.0], &c, &[1.0; 2], &[0.0; 2], 0.1, 0.0, None)).contains("'schedule'"));
        assert!(e(Scheduled::new(&[0.0, f64::INFINITY], &c, &[1.0; 2], &[0.0; 2], 0.1, 0.0, None)).contains("'schedule'"));
        assert!(e(Scheduled::new(&[0.0, 1.0], &c[..1], &[1.0; 2], &[0.0; 2], 0.1, 0.0, None)).contains("'c'"));
        assert!(e(Scheduled::new(&[0.0, 1.0], &[vec![0.0; 5], vec![0.0; 4]], &[1.0; 2], &[0.0; 2], 0.1, 0.0, None)).contains("'c'"));
        assert!(e(Scheduled::new(&[0.0, 1.0], &c, &[1.0; 3], &[0.0; 2], 0.1, 0.0, None)).contains("'integral_u_weight'"));
        assert!(e(Scheduled::new(&[0.0, 1.0], &c, &[1.0; 2], &[0.0, f64::NAN], 0.1, 0.0, None)).contains("'integral_y_weight'"));
        assert!(e(Scheduled::new(&[0.0, 1.0], &c, &[1.0; 2], &[0.0; 2], 0.0, 0.0, None)).contains("'frame_s'"));
        assert!(e(Scheduled::new(&[0.0, 1.0], &c, &[1.0; 2], &[0.0; 2], 0.1, 0.0, Some(-1.0))).contains("'integral_leak_s'"));
        let s: Vec<f64> = (0..33).map(|i| i as f64).collect();
        assert!(e(Scheduled::new(&s, &vec![vec![0.0; 5]; 33], &[1.0; 33], &[0.0; 33], 0.1, 0.0, None)).contains("'schedule'"));
    }
}
