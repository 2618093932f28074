//! Reference-model state-space predictors of Sec. 4.5: the five-coefficient
//! form, Eqs. (4.42), (4.43), (4.57), and the full n-state form
//! `x_p = Phi x + Psi B u`, `y_p = C x_p` (Eq. (4.41)).
//!
//! Both read the regressors `r = [y, y', y'', u, I]`, where `I` is a running
//! trapezoidal integral over frames of `w_u u + w_y y`:
//!
//! ```text
//! I(0) = integral_init,  I(k) = I(k-1) + T/2 [g(k) + g(k-1)],  g = w_u u + w_y y
//! ```
//!
//! With the report's `x4 = b0 integral(u)` (Eq. (4.33)) use `w_u = 1, w_y = 0`
//! and `c4 = phi_14 b0`; with the exact observable form `x4 = integral(b0 u -
//! a0 y)` (NOTES.md) use `c4 = phi_14`, `w_u = b0`, `w_y = -a0`.
//! The design (Phi, Psi, the c's, the state map) is done in Python
//! (`delaycomp.statespace`).
//!
//! # Non-finite and implausible samples, and recovery
//! The input guard of [`crate::filter`] holds a non-finite sample, or one
//! beyond `max_abs`, at the last accepted value, and marks the frame
//! disturbed. Holding is harmless for the memoryless terms, but the integral
//! would integrate the held value for as long as the dropout lasts and keep
//! the result for good (a 10 s NaN dropout of u left a bias of 0.8 on a
//! signal of amplitude 1.5; one frame of u = 1e300 gave outputs near 5e296
//! for the rest of the run). So on a disturbed frame the integral is frozen,
//! and at the first clean frame after it the integral restarts at
//! `integral_init`, as in a fresh filter: from that frame on the predictor
//! equals a fresh one fed the same tail, exactly. Finite input within
//! `max_abs` is integrated as it comes; to forget any history, give
//! `integral_leak_s = tau`: `I(k) = a I(k-1) + T/2 [g(k) + g(k-1)]`,
//! `a = exp(-T/tau)` (a first-order washout; it changes the predictor, so it
//! is off by default).

// Index loops mirror the equations' subscripts; negated comparisons (`!(x > 0.0)`)
// are deliberate: they also reject NaN.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

use crate::error::{Error, Result};

/// Number of regressors `[y, dy, ddy, u, I]`.
pub const N_REGRESSORS: usize = 5;

/// Largest state dimension of the full form.
pub const MAX_STATES: usize = 8;

/// The running trapezoidal integral shared by both forms.
#[derive(Debug, Clone)]
pub struct Integral {
    frame_s: f64,
    w_u: f64,
    w_y: f64,
    init: f64,
    value: f64,
    g_prev: f64,
    started: bool,
    /// exp(-T/tau) with `integral_leak_s` = tau; 1 without a leak.
    decay: f64,
    /// The next frame is disturbed: freeze, then restart.
    frozen: bool,
}

impl Integral {
    /// Validate `frame_s > 0` and finite weights (keys named as in JSON).
    pub fn new(frame_s: f64, w_u: f64, w_y: f64, init: f64) -> Result<Self> {
        if !frame_s.is_finite() || frame_s <= 0.0 {
            return Err(Error::param("frame_s", format!("must be finite and > 0, got {frame_s}")));
        }
        for (k, x) in [("integral_u_weight", w_u), ("integral_y_weight", w_y), ("integral_init", init)] {
            if !x.is_finite() {
                return Err(Error::param(k, format!("must be finite, got {x}")));
            }
        }
        Ok(Integral { frame_s, w_u, w_y, init, value: init, g_prev: 0.0, started: false, decay: 1.0, frozen: false })
    }

    /// Leak the integral with time constant `leak_s` (JSON `integral_leak_s`,
    /// finite and > 0).
    pub fn with_leak(mut self, leak_s: f64) -> Result<Self> {
        if !leak_s.is_finite() || leak_s <= 0.0 {
            return Err(Error::param("integral_leak_s", format!("must be finite and > 0, got {leak_s}")));
        }
        self.decay = (-self.frame_s / leak_s).exp();
        Ok(self)
    }

    /// The next frame's inputs were replaced by the input guard: hold I on
    /// it and restart at `integral_init` at the next clean frame.
    pub fn disturb(&mut self) {
        self.frozen = true;
    }

    /// Advance one frame and return I(k).
    #[inline]
    pub fn step(&mut self, y: f64, u: f64) -> f64 {
        if self.frozen {
            self.frozen = false;
            self.started = false;
            return self.value;
        }
        let g = self.w_u * u + self.w_y * y;
        if self.started {
            // With no leak, decay = 1 and this is exactly `value += ...`.
            self.value = self.decay * self.value + 0.5 * self.frame_s * (g + self.g_prev);
        } else {
            self.value = self.init;
            self.started = true;
        }
        self.g_prev = g;
        self.value
    }

    /// Back to I = integral_init at the next sample.
    pub fn reset(&mut self) {
        self.value = self.init;
        self.g_prev = 0.0;
        self.started = false;
        self.frozen = false;
    }
}

/// `y_p = c . [y, y', y'', u, I]`, Eqs. (4.42)/(4.43)/(4.57).
#[derive(Debug, Clone)]
pub struct StateSpaceCoeff {
    c: [f64; N_REGRESSORS],
    integral: Integral,
}

impl StateSpaceCoeff {
    /// `c` must hold exactly 5 finite values.
    pub fn new(c: &[f64], integral: Integral) -> Result<Self> {
        if c.len() != N_REGRESSORS {
            return Err(Error::param("c", format!("needs exactly {N_REGRESSORS} coefficients c0..c4, got {}", c.len())));
        }
        let mut cc = [0.0; N_REGRESSORS];
        cc.copy_from_slice(c);
        Ok(StateSpaceCoeff { c: cc, integral })
    }

    /// The coefficients.
    pub fn coefficients(&self) -> &[f64] {
        &self.c
    }

    /// One frame.
    #[inline]
    pub fn step(&mut self, y: f64, dy: f64, ddy: f64, u: f64) -> f64 {
        let i = self.integral.step(y, u);
        let c = &self.c;
        c[0] * y + c[1] * dy + c[2] * ddy + c[3] * u + c[4] * i
    }

    /// Many frames of clean input at once, bit for bit equal to
    /// [`StateSpaceCoeff::step`] frame by frame. The block form splits the
    /// arithmetic in two passes over [`SS_BLOCK`] frames: the memoryless part
    /// `((c0 y + c1 y') + c2 y'') + c3 u` and the integral's increments
    /// `T/2 (g(k) + g(k-1))` vectorize; what is left is the integral's
    /// recursion, one dependent add per frame (a multiply-add with a leak),
    /// and `+ c4 I`, in the order `step` sums them.
    pub fn process_block(&mut self, y: &[f64], dy: &[f64], ddy: &[f64], u: &[f64], out: &mut [f64]) {
        let n = y.len();
        let (dy, ddy, u, out) = (&dy[..n], &ddy[..n], &u[..n], &mut out[..n]);
        let mut k0 = 0;
        // A fresh or disturbed integral starts (or freezes) on its first frame.
        while k0 < n && (self.integral.frozen || !self.integral.started) {
            out[k0] = self.step(y[k0], dy[k0], ddy[k0], u[k0]);
            k0 += 1;
        }
        let c = self.c;
        let it = &mut self.integral;
        let (w_u, w_y, half_t, decay) = (it.w_u, it.w_y, 0.5 * it.frame_s, it.decay);
        let (mut value, mut g_prev) = (it.value, it.g_prev);
        let mut inc = [0.0; SS_BLOCK];
        while k0 < n {
            let k1 = (k0 + SS_BLOCK).min(n);
            let m = k1 - k0;
            let (ys, dys, ddys, us) = (&y[k0..k1], &dy[k0..k1], &ddy[k0..k1], &u[k0..k1]);
            let os = &mut out[k0..k1];
            for ((((o, &yk), &dk), &ak), &uk) in os.iter_mut().zip(ys).zip(dys).zip(ddys).zip(us) {
                *o = c[0] * yk + c[1] * dk + c[2] * ak + c[3] * uk;
            }
            let inc = &mut inc[..m];
            for ((d, &yk), &uk) in inc.iter_mut().zip(ys).zip(us) {
                let g = w_u * uk + w_y * yk;
                *d = half_t * (g + g_prev);
                g_prev = g;
            }
            if decay == 1.0 {
                // 1.0 * I == I exactly: the leak-free recursion is one add.
                for (o, &d) in os.iter_mut().zip(inc.iter()) {
                    value += d;
                    *o += c[4] * value;
                }
            } else {
                for (o, &d) in os.iter_mut().zip(inc.iter()) {
                    value = decay * value + d;
                    *o += c[4] * value;
                }
            }
            k0 = k1;
        }
        it.value = value;
        it.g_prev = g_prev;
    }

    /// Forget the integral.
    pub fn reset(&mut self) {
        self.integral.reset();
    }

    /// See [`Integral::disturb`].
    pub fn disturb(&mut self) {
        self.integral.disturb();
    }
}

/// Frames per pass of [`StateSpaceCoeff::process_block`] (its increments
/// live on the stack).
pub const SS_BLOCK: usize = 128;

/// Full form: `x = M r`, `x_p = Phi x + (Psi B) u`, `y_p = c_out . x_p`.
#[derive(Debug, Clone)]
pub struct StateSpaceFull {
    n: usize,
    phi: [[f64; MAX_STATES]; MAX_STATES],
    psi_b: [f64; MAX_STATES],
    c_out: [f64; MAX_STATES],
    map: [[f64; N_REGRESSORS]; MAX_STATES],
    integral: Integral,
}

fn check_finite(key: &str, v: &[f64]) -> Result<()> {
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(Error::param(key, format!("element {i} is not finite")));
    }
    Ok(())
}

impl StateSpaceFull {
    /// `phi` n x n (rows), `psi_b` n, `c_out` n, `state_map` n x 5; n <= 8.
    pub fn new(phi: &[Vec<f64>], psi_b: &[f64], c_out: &[f64], state_map: &[Vec<f64>], integral: Integral) -> Result<Self> {
        let n = phi.len();
        if n == 0 || n > MAX_STATES {
            return Err(Error::param("phi", format!("needs 1..={MAX_STATES} rows, got {n}")));
        }
        for (i, row) in phi.iter().enumerate() {
            if row.len() != n {
                return Err(Error::param("phi", format!("must be {n} x {n}; row {i} has {} values", row.len())));
            }
            check_finite("phi", row)?;
        }
        if psi_b.len() != n {
            return Err(Error::param("psi_b", format!("needs {n} values (the state dimension), got {}", psi_b.len())));
        }
        check_finite("psi_b", psi_b)?;
        if c_out.len() != n {
            return Err(Error::param("c_out", format!("needs {n} values (the state dimension), got {}", c_out.len())));
        }
        check_finite("c_out", c_out)?;
        if state_map.len() != n {
            return Err(Error::param("state_map", format!("must be {n} x {N_REGRESSORS}; got {} rows", state_map.len())));
        }
        for (i, row) in state_map.iter().enumerate() {
            if row.len() != N_REGRESSORS {
                return Err(Error::param(
                    "state_map",
                    format!("must be {n} x {N_REGRESSORS} (weights of y, dy, ddy, u, I); row {i} has {} values", row.len()),
                ));
            }
            check_finite("state_map", row)?;
        }
        let mut f = StateSpaceFull {
            n,
            phi: [[0.0; MAX_STATES]; MAX_STATES],
            psi_b: [0.0; MAX_STATES],
            c_out: [0.0; MAX_STATES],
            map: [[0.0; N_REGRESSORS]; MAX_STATES],
            integral,
        };
        for i in 0..n {
            f.phi[i][..n].copy_from_slice(&phi[i]);
            f.map[i].copy_from_slice(&state_map[i]);
        }
        f.psi_b[..n].copy_from_slice(psi_b);
        f.c_out[..n].copy_from_slice(c_out);
        Ok(f)
    }

    /// The equivalent five coefficients `c = M^T Phi^T c_out + (c_out . psi_b) e_u`.
    pub fn equivalent_coefficients(&self) -> [f64; N_REGRESSORS] {
        let n = self.n;
        let mut w = [0.0; MAX_STATES];
        for j in 0..n {
            for i in 0..n {
                w[j] += self.c_out[i] * self.phi[i][j];
            }
        }
        let mut c = [0.0; N_REGRESSORS];
        for (q, cq) in c.iter_mut().enumerate() {
            for j in 0..n {
                *cq += w[j] * self.map[j][q];
            }
        }
        for i in 0..n {
            c[3] += self.c_out[i] * self.psi_b[i];
        }
        c
    }

    /// One frame: form x, propagate, read out.
    #[inline]
    pub fn step(&mut self, y: f64, dy: f64, ddy: f64, u: f64) -> f64 {
        let n = self.n;
        let r = [y, dy, ddy, u, self.integral.step(y, u)];
        let mut x = [0.0; MAX_STATES];
        for i in 0..n {
            let mut acc = 0.0;
            for q in 0..N_REGRESSORS {
                acc += self.map[i][q] * r[q];
            }
            x[i] = acc;
        }
        let mut yp = 0.0;
        for i in 0..n {
            let mut xp = self.psi_b[i] * u;
            for j in 0..n {
                xp += self.phi[i][j] * x[j];
            }
            yp += self.c_out[i] * xp;
        }
        yp
    }

    /// Forget the integral.
    pub fn reset(&mut self) {
        self.integral.reset();
    }

    /// See [`Integral::disturb`].
    pub fn disturb(&mut self) {
        self.integral.disturb();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trapezoidal_integral() {
        let mut i = Integral::new(0.5, 1.0, 0.0, 2.0).unwrap();
        assert_eq!(i.step(0.0, 1.0), 2.0);
        assert_eq!(i.step(0.0, 3.0), 3.0); // + 0.25 * (1 + 3)
        assert_eq!(i.step(9.0, 3.0), 4.5);
        let mut j = Integral::new(1.0, 0.0, -2.0, 0.0).unwrap();
        j.step(1.0, 0.0);
        assert_eq!(j.step(1.0, 5.0), -2.0);
        assert!(Integral::new(0.0, 1.0, 0.0, 0.0).unwrap_err().to_string().contains("'frame_s'"));
        assert!(Integral::new(0.1, f64::NAN, 0.0, 0.0).unwrap_err().to_string().contains("'integral_u_weight'"));
    }

    #[test]
    fn coefficient_form_is_a_dot_product() {
        let c = [1.0, 0.19, 0.017, 4e-4, 3.5e-5];
        let mut f = StateSpaceCoeff::new(&c, Integral::new(0.1, 1.0, 0.0, 0.0).unwrap()).unwrap();
        let out = f.step(1.0, 2.0, 3.0, 4.0);
        assert!((out - (1.0 + 0.38 + 0.051 + 16e-4)).abs() < 1e-15);
        let out = f.step(1.0, 2.0, 3.0, 6.0); // I = 0.05 * 10 = 0.5
        assert!((out - (1.0 + 0.38 + 0.051 + 24e-4 + 0.5 * 3.5e-5)).abs() < 1e-15);
        assert!(StateSpaceCoeff::new(&[1.0; 4], Integral::new(0.1, 1.0, 0.0, 0.0).unwrap()).is_err());
    }

    #[test]
    fn full_form_equals_its_coefficient_form() {
        let phi = vec![vec![1.0, 0.2, 0.02], vec![-0.1, 0.9, 0.2], vec![-0.3, -0.5, 0.8]];
        let map = vec![vec![1.0, 0.0, 0.0, 0.0, 0.0], vec![2.0, 1.0, 0.0, 0.0, 0.0], vec![0.0, 0.0, 0.0, 0.0, 1.0]];
        let integ = Integral::new(0.02, 0.7, -0.3, 0.1).unwrap();
        let mut full = StateSpaceFull::new(&phi, &[0.01, 0.1, 0.3], &[1.0, 0.0, 0.0], &map, integ.clone()).unwrap();
        let mut coef = StateSpaceCoeff::new(&full.equivalent_coefficients(), integ).unwrap();
        for k in 0..100 {
            let t = k as f64 * 0.02;
            let (a, b) = (full.step(t.sin(), t.cos(), -t.sin(), (3.0 * t).cos()), coef.step(t.sin(), t.cos(), -t.sin(), (3.0 * t).cos()));
            assert!((a - b).abs() < 1e-12);
        }
    }

    #[test]
    fn coefficient_block_equals_step_bit_for_bit() {
        let c = [0.979, 0.19, 0.0127, 0.0103, 0.033];
        for leak in [None, Some(2.0)] {
            let mut integ = Integral::new(1.0 / 60.0, 0.7, -0.3, 0.25).unwrap();
            if let Some(tau) = leak {
                integ = integ.with_leak(tau).unwrap();
            }
            let mut a = StateSpaceCoeff::new(&c, integ).unwrap();
            let mut s = a.clone();
            let n = 700;
            let sig = |f: f64| (0..n).map(|k| (k as f64 * f).sin() * 1.3 + 0.2).collect::<Vec<f64>>();
            let (y, dy, ddy, u) = (sig(0.05), sig(0.11), sig(0.31), sig(0.07));
            let mut out = vec![0.0; n];
            // Blocks shorter than, equal to and longer than SS_BLOCK, and a
            // disturbance between two of them.
            for (lo, hi) in [(0, 1), (1, 5), (5, 133), (133, 261), (261, 262), (262, n)] {
                if lo == 261 {
                    a.disturb();
                }
                a.process_block(&y[lo..hi], &dy[lo..hi], &ddy[lo..hi], &u[lo..hi], &mut out[lo..hi]);
            }
            for k in 0..n {
                if k == 261 {
                    s.disturb();
                }
                assert_eq!(out[k], s.step(y[k], dy[k], ddy[k], u[k]), "leak {leak:?}, k {k}");
            }
        }
    }

    #[test]
    fn full_form_validates_shapes() {
        let integ = || Integral::new(0.02, 1.0, 0.0, 0.0).unwrap();
        let map = vec![vec![1.0, 0.0, 0.0, 0.0, 0.0]];
        assert!(StateSpaceFull::new(&[vec![1.0, 2.0]], &[0.0], &[1.0], &map, integ()).unwrap_err().to_string().contains("'phi'"));
        assert!(StateSpaceFull::new(&[vec![1.0]], &[0.0, 1.0], &[1.0], &map, integ()).unwrap_err().to_string().contains("'psi_b'"));
        assert!(StateSpaceFull::new(&[vec![1.0]], &[0.0], &[], &map, integ()).unwrap_err().to_string().contains("'c_out'"));
        assert!(StateSpaceFull::new(&[vec![1.0]], &[0.0], &[1.0], &[vec![1.0]], integ()).unwrap_err().to_string().contains("'state_map'"));
        assert!(StateSpaceFull::new(&vec![vec![0.0; 9]; 9], &[0.0; 9], &[1.0; 9], &vec![vec![0.0; 5]; 9], integ()).is_err());
    }

    #[test]
    fn a_disturbance_restarts_the_integral_and_the_leak_forgets() {
        let mut i = Integral::new(0.5, 1.0, 0.0, 2.0).unwrap();
        i.step(0.0, 1.0);
        assert_eq!(i.step(0.0, 3.0), 3.0);
        i.disturb();
        assert_eq!(i.step(0.0, 3.0), 3.0); // frozen on the disturbed frame
        assert_eq!(i.step(0.0, 5.0), 2.0); // restarted at integral_init
        assert_eq!(i.step(0.0, 1.0), 3.5); // + 0.25 * (5 + 1)
        // Leak: I(k) = a I(k-1) + T/2 (g + g_prev), a = exp(-T/tau).
        let mut l = Integral::new(0.5, 1.0, 0.0, 4.0).unwrap().with_leak(2.0).unwrap();
        l.step(0.0, 0.0);
        let a = (-0.25f64).exp();
        assert!((l.step(0.0, 0.0) - 4.0 * a).abs() < 1e-15);
        assert!((l.step(0.0, 2.0) - (4.0 * a * a + 0.5)).abs() < 1e-15);
        assert!(Integral::new(0.5, 1.0, 0.0, 0.0).unwrap().with_leak(0.0).unwrap_err().to_string().contains("'integral_leak_s'"));
    }
}
