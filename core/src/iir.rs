//! Fixed-capacity IIR section in transposed direct form II.
//!
//! Used by the discrete Pade delay, Eqs. (2.7)-(2.8), and the discrete lead/lag,
//! Eqs. (3.8)-(3.9). The convention is scipy's `lfilter`:
//!
//! ```text
//! a0 y(k) = b0 x(k) + b1 x(k-1) + ... + bn x(k-n) - a1 y(k-1) - ... - an y(k-n)
//! ```
//!
//! with `a0` normalised to 1 at construction. Eq. (2.8)'s alpha_i are `a[i]` and
//! its beta_i are `b[i]`; Eq. (3.9)'s `(z + c_n)/(z + c_d)` is `b = g[1, c_n]`,
//! `a = [1, c_d]`.

use crate::error::{Error, Result};

/// Largest order an [`Iir`] holds without allocating.
pub const MAX_ORDER: usize = 8;

/// A stable IIR filter of order at most [`MAX_ORDER`].
#[derive(Debug, Clone)]
pub struct Iir {
    b: [f64; MAX_ORDER + 1],
    a: [f64; MAX_ORDER + 1],
    z: [f64; MAX_ORDER],
    order: usize,
    primed: bool,
}

impl Iir {
    /// Build from numerator `b` and denominator `a` (highest power of z first,
    /// i.e. coefficients of z^0, z^-1, ...). Rejects an unstable or marginally
    /// stable denominator (Jury/Schur-Cohn test), `a[0] == 0`, non-finite values
    /// and orders above [`MAX_ORDER`].
    pub fn new(b: &[f64], a: &[f64]) -> Result<Self> {
        if b.is_empty() {
            return Err(Error::param("b", "needs at least one coefficient"));
        }
        if a.is_empty() {
            return Err(Error::param("a", "needs at least one coefficient"));
        }
        for (name, v) in [("b", b), ("a", a)] {
            if let Some(x) = v.iter().find(|x| !x.is_finite()) {
                return Err(Error::param(name, format!("coefficient {x} is not finite")));
            }
        }
        let order = b.len().max(a.len()) - 1;
        if order > MAX_ORDER {
            let name = if a.len() > b.len() { "a" } else { "b" };
            return Err(Error::param(name, format!("order {order} exceeds the core's maximum {MAX_ORDER}")));
        }
        if a[0] == 0.0 {
            return Err(Error::param("a", "a[0] must be non-zero"));
        }
        let mut bb = [0.0; MAX_ORDER + 1];
        let mut aa = [0.0; MAX_ORDER + 1];
        for (i, x) in b.iter().enumerate() {
            bb[i] = x / a[0];
        }
        for (i, x) in a.iter().enumerate() {
            aa[i] = x / a[0];
        }
        // Dividing by a tiny a[0] can overflow; an infinite coefficient would
        // turn a zero input into NaN.
        for (name, v) in [("b", &bb), ("a", &aa)] {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(Error::param(name, format!("coefficients divided by a[0] = {} overflow", a[0])));
            }
        }
        if !schur_cohn_stable(&aa[..=order]) {
            return Err(Error::param("a", format!("denominator {a:?} has a pole on or outside the unit circle")));
        }
        Ok(Iir { b: bb, a: aa, z: [0.0; MAX_ORDER], order, primed: false })
    }

    /// Steady-state (DC) gain sum(b)/sum(a).
    pub fn dc_gain(&self) -> f64 {
        let n = self.order + 1;
        self.b[..n].iter().sum::<f64>() / self.a[..n].iter().sum::<f64>()
    }

    /// One sample. On the first sample after construction or `reset` the state
    /// is set to the steady state of a constant input equal to `x` (scipy's
    /// `lfilter_zi(b, a) * x`), so a filter started at a non-zero attitude has
    /// no start-up transient.
    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        let n = self.order;
        if n == 0 {
            return self.b[0] * x;
        }
        if !self.primed {
            self.prime(x);
        }
        let y = self.b[0] * x + self.z[0];
        for i in 0..n - 1 {
            self.z[i] = self.b[i + 1] * x - self.a[i + 1] * y + self.z[i + 1];
        }
        self.z[n - 1] = self.b[n] * x - self.a[n] * y;
        y
    }

    /// Many samples at once; the same arithmetic as [`Iir::step`], with the
    /// state kept in registers for orders 1 and 2.
    pub fn process_block(&mut self, x: &[f64], out: &mut [f64]) {
        let n = self.order;
        if x.is_empty() {
            return;
        }
        if n > 0 && !self.primed {
            self.prime(x[0]);
        }
        match n {
            0 => {
                for (o, &xi) in out.iter_mut().zip(x) {
                    *o = self.b[0] * xi;
                }
            }
            1 => {
                let (b0, b1, a1) = (self.b[0], self.b[1], self.a[1]);
                let mut z0 = self.z[0];
                for (o, &xi) in out.iter_mut().zip(x) {
                    let y = b0 * xi + z0;
                    z0 = b1 * xi - a1 * y;
                    *o = y;
                }
                self.z[0] = z0;
            }
            2 => {
                let (b0, b1, b2, a1, a2) = (self.b[0], self.b[1], self.b[2], self.a[1], self.a[2]);
                let (mut z0, mut z1) = (self.z[0], self.z[1]);
                for (o, &xi) in out.iter_mut().zip(x) {
                    let y = b0 * xi + z0;
                    z0 = b1 * xi - a1 * y + z1;
                    z1 = b2 * xi - a2 * y;
                    *o = y;
                }
                self.z[0] = z0;
                self.z[1] = z1;
            }
            _ => {
                for (o, &xi) in out.iter_mut().zip(x) {
                    *o = self.step(xi);
                }
            }
        }
    }

    fn prime(&mut self, x: f64) {
        let n = self.order;
        let y = self.dc_gain() * x;
        self.z[n - 1] = self.b[n] * x - self.a[n] * y;
        for i in (0..n - 1).rev() {
            self.z[i] = self.b[i + 1] * x - self.a[i + 1] * y + self.z[i + 1];
        }
        self.primed = true;
    }

    /// Forget all history; the next sample primes the state again.
    pub fn reset(&mut self) {
        self.z = [0.0; MAX_ORDER];
        self.primed = false;
    }
}

/// Schur-Cohn step-down test: true when every root of
/// `a[0] z^n + a[1] z^(n-1) + ... + a[n]` lies strictly inside the unit circle.
/// Allocation-free: works on a fixed-size copy.
#[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(|k| < 1)` also rejects NaN
pub fn schur_cohn_stable(a: &[f64]) -> bool {
    let mut p = [0.0; MAX_ORDER + 1];
    let mut n = a.len() - 1;
    p[..=n].copy_from_slice(a);
    while n > 0 {
        // Reflection coefficient k = p[n]/p[0]; |k| < 1 is necessary.
        let k = p[n] / p[0];
        if !(k.abs() < 1.0) {
            return false;
        }
        let mut q = [0.0; MAX_ORDER + 1];
        for i in 0..n {
            q[i] = p[i] - k * p[n - i];
        }
        p = q;
        n -= 1;
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stability_test_matches_known_polynomials() {
        assert!(schur_cohn_stable(&[1.0, -0.5]));
        assert!(!schur_cohn_stable(&[1.0, -1.0])); // integrator: marginal
        assert!(!schur_cohn_stable(&[1.0, -2.5, 1.0])); // roots 2 and 0.5
        assert!(schur_cohn_stable(&[1.0, -1.0, 0.5])); // complex pair |z| = 0.707
        assert!(!schur_cohn_stable(&[1.0, 0.0, 1.0])); // roots on the circle
    }

    #[test]
    fn rejects_unstable_and_non_finite() {
        assert!(matches!(Iir::new(&[1.0], &[1.0, -1.1]), Err(Error::InvalidParameter { .. })));
        assert!(Iir::new(&[f64::NAN], &[1.0]).is_err());
        assert!(Iir::new(&[1.0], &[0.0, 1.0]).is_err());
        assert!(Iir::new(&[1.0; 12], &[1.0]).is_err());
    }

    #[test]
    fn first_order_matches_hand_recursion() {
        let mut f = Iir::new(&[0.5, 0.2], &[1.0, -0.3]).unwrap();
        // Primed at x=0: zero state.
        let xs = [0.0, 1.0, 2.0, -1.0];
        let mut y_prev = 0.0;
        let mut x_prev = 0.0;
        for &x in &xs {
            let y = f.step(x);
            let expect = 0.5 * x + 0.2 * x_prev + 0.3 * y_prev;
            assert!((y - expect).abs() < 1e-15);
            y_prev = y;
            x_prev = x;
        }
    }

    #[test]
    fn block_equals_step_bit_for_bit() {
        for (b, a) in [
            (vec![2.0], vec![1.0]),
            (vec![0.5, 0.2], vec![1.0, -0.3]),
            (vec![0.2, 0.1, 0.05], vec![1.0, -0.5, 0.1]),
            (vec![0.1, 0.2, 0.1, 0.05], vec![1.0, -0.4, 0.1, 0.02]),
        ] {
            let mut f = Iir::new(&b, &a).unwrap();
            let mut g = f.clone();
            let x: Vec<f64> = (0..50).map(|k| (k as f64 * 0.37).sin() + 1.0).collect();
            let mut out = vec![0.0; 50];
            f.process_block(&x[..7], &mut out[..7]);
            f.process_block(&x[7..], &mut out[7..]);
            for k in 0..50 {
                assert_eq!(out[k], g.step(x[k]));
            }
        }
    }

    #[test]
    fn priming_gives_steady_state() {
        let mut f = Iir::new(&[0.2, 0.1, 0.05], &[1.0, -0.5, 0.1]).unwrap();
        let g = f.dc_gain();
        for _ in 0..5 {
            assert!((f.step(3.0) - 3.0 * g).abs() < 1e-12);
        }
    }
}
