//! Predictors that integrate a short velocity history: the extrapolator of
//! Eq. (3.17) and the McFarland predictor of Eqs. (3.10)-(3.11).
//!
//! ```text
//! y_p(k) = y(k) + b0 v(k) + b1 v(k-1) + ... + b_{m-1} v(k-m+1)
//! ```
//!
//! The extrapolator is the case m = 1, b0 = t_d.

use crate::error::{Error, Result};

/// Longest velocity history a [`VelocityFir`] holds.
pub const MAX_TAPS: usize = 16;

/// Fixed-coefficient velocity-history predictor.
#[derive(Debug, Clone)]
pub struct VelocityFir {
    b: [f64; MAX_TAPS],
    v: [f64; MAX_TAPS],
    taps: usize,
    primed: bool,
}

impl VelocityFir {
    /// `b[i]` multiplies v(k-i), in seconds (v in units/s, y in units).
    pub fn new(b: &[f64]) -> Result<Self> {
        if b.is_empty() || b.len() > MAX_TAPS {
            return Err(Error::param("b", format!("needs 1..={MAX_TAPS} coefficients, got {}", b.len())));
        }
        if let Some(x) = b.iter().find(|x| !x.is_finite()) {
            return Err(Error::param("b", format!("coefficient {x} is not finite")));
        }
        let mut bb = [0.0; MAX_TAPS];
        bb[..b.len()].copy_from_slice(b);
        Ok(VelocityFir { b: bb, v: [0.0; MAX_TAPS], taps: b.len(), primed: false })
    }

    /// The extrapolator of Eq. (3.17), `y_p = y + t_d v`.
    pub fn extrapolator(delay_s: f64) -> Result<Self> {
        if !delay_s.is_finite() || delay_s <= 0.0 {
            return Err(Error::param("delay_s", format!("must be finite and > 0, got {delay_s}")));
        }
        Self::new(&[delay_s])
    }

    /// One sample of y and v. The velocity history is primed with the first v.
    #[inline]
    pub fn step(&mut self, y: f64, v: f64) -> f64 {
        let m = self.taps;
        if !self.primed {
            self.v[..m].fill(v);
            self.primed = true;
        }
        // Shift the history; m is tiny (3 in the report), so a shift beats a ring.
        for i in (1..m).rev() {
            self.v[i] = self.v[i - 1];
        }
        self.v[0] = v;
        let mut acc = 0.0;
        for i in 0..m {
            acc += self.b[i] * self.v[i];
        }
        y + acc
    }

    /// Many samples at once; the same arithmetic, in the same order, as
    /// [`VelocityFir::step`] sample by sample.
    pub fn process_block(&mut self, y: &[f64], v: &[f64], out: &mut [f64]) {
        let m = self.taps;
        let n = y.len();
        // The first m-1 outputs reach back into the stored history.
        let head = (m - 1).min(n);
        for k in 0..head {
            out[k] = self.step(y[k], v[k]);
        }
        if n == head {
            return;
        }
        if !self.primed {
            // m == 1: nothing stepped yet.
            self.primed = true;
        }
        match m {
            1 => fir_block::<1>(&self.b, y, v, out, head),
            2 => fir_block::<2>(&self.b, y, v, out, head),
            3 => fir_block::<3>(&self.b, y, v, out, head),
            4 => fir_block::<4>(&self.b, y, v, out, head),
            5 => fir_block::<5>(&self.b, y, v, out, head),
            6 => fir_block::<6>(&self.b, y, v, out, head),
            7 => fir_block::<7>(&self.b, y, v, out, head),
            8 => fir_block::<8>(&self.b, y, v, out, head),
            _ => {
                for k in head..n {
                    let mut acc = 0.0;
                    for i in 0..m {
                        acc += self.b[i] * v[k - i];
                    }
                    out[k] = y[k] + acc;
                }
            }
        }
        for i in 0..m {
            self.v[i] = v[n - 1 - i];
        }
    }

    /// [`VelocityFir::process_block`] with the input guard of
    /// [`crate::filter::Filter::process`] checked after the kernel instead of
    /// before it: the kernel reads the block from memory (its arithmetic
    /// overlaps the loads), then the guard's sum test reads it from L1 (a
    /// scan before the kernel would be a pass over memory with nothing to
    /// overlap). The block counts as clean when `sum |y| + |v| <= max_abs`,
    /// which proves every sample within the bound (see `block_within` in
    /// `filter.rs`). Returns false, with the state as before the call and
    /// `out` scratch, when it does not: the caller then guards the block
    /// sample by sample. When true, this is `process_block`, bit for bit.
    pub fn process_block_within(&mut self, y: &[f64], v: &[f64], out: &mut [f64], max_abs: f64) -> bool {
        let saved = self.clone();
        self.process_block(y, v, out);
        // `!(sum <= max_abs)` is also true for a NaN sum.
        if !(crate::filter::abs_sum(y) + crate::filter::abs_sum(v) <= max_abs) {
            *self = saved;
            return false;
        }
        true
    }

    /// The coefficients b (seconds).
    pub fn coefficients(&self) -> &[f64] {
        &self.b[..self.taps]
    }

    /// Forget the history.
    pub fn reset(&mut self) {
        self.v = [0.0; MAX_TAPS];
        self.primed = false;
    }
}

/// `out[k] = y[k] + sum_i b[i] v[k - i]` for `k >= start = M - 1`, summed in
/// the order of [`VelocityFir::step`] (so bit for bit equal to it). Written
/// over `windows` and zipped slices so that no index is bounds-checked and
/// the loop over k vectorizes.
#[inline]
fn fir_block<const M: usize>(b: &[f64; MAX_TAPS], y: &[f64], v: &[f64], out: &mut [f64], start: usize) {
    debug_assert_eq!(start, M - 1);
    let mut bb = [0.0; M];
    bb.copy_from_slice(&b[..M]);
    let n = y.len();
    let (y, out) = (&y[start..n], &mut out[start..n]);
    // Window j is v[j..j + M]; its last value is v[k] with k = j + M - 1.
    for ((o, &yk), w) in out.iter_mut().zip(y).zip(v[..n].windows(M)) {
        let mut acc = 0.0;
        for i in 0..M {
            acc += bb[i] * w[M - 1 - i];
        }
        *o = yk + acc;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mcfarland_difference_equation() {
        let b = [2.9979, -5.5197, 2.7219];
        let mut f = VelocityFir::new(&b).unwrap();
        let v = [0.1, 0.1015, 0.1029, 0.0877, 0.0754];
        let mut hist = [v[0]; 3];
        for (k, &vk) in v.iter().enumerate() {
            hist = [vk, hist[0], hist[1]];
            let y = 0.01 * k as f64;
            let expect = y + b[0] * hist[0] + b[1] * hist[1] + b[2] * hist[2];
            assert!((f.step(y, vk) - expect).abs() < 1e-15);
        }
    }

    #[test]
    fn block_equals_step_bit_for_bit() {
        for taps in 1..=6 {
            let b: Vec<f64> = (0..taps).map(|i| 0.3 - 0.17 * i as f64).collect();
            let mut a = VelocityFir::new(&b).unwrap();
            let mut s = a.clone();
            let y: Vec<f64> = (0..40).map(|k| (k as f64 * 0.3).sin()).collect();
            let v: Vec<f64> = (0..40).map(|k| (k as f64 * 0.7).cos()).collect();
            let mut out = vec![0.0; 40];
            // Two blocks, the first shorter than the history.
            a.process_block(&y[..2], &v[..2], &mut out[..2]);
            a.process_block(&y[2..], &v[2..], &mut out[2..]);
            for k in 0..40 {
                assert_eq!(out[k], s.step(y[k], v[k]), "taps {taps}, k {k}");
            }
        }
    }

    #[test]
    fn guarded_block_equals_block_or_leaves_the_state_alone() {
        for taps in [1usize, 3, 6, 8, 9] {
            let b: Vec<f64> = (0..taps).map(|i| 0.3 - 0.17 * i as f64).collect();
            let y: Vec<f64> = (0..40).map(|k| (k as f64 * 0.3).sin()).collect();
            let v: Vec<f64> = (0..40).map(|k| (k as f64 * 0.7).cos()).collect();
            let (mut a, mut s) = (VelocityFir::new(&b).unwrap(), VelocityFir::new(&b).unwrap());
            let (mut out, mut want) = (vec![0.0; 40], vec![0.0; 40]);
            // Clean blocks run and equal the block form bit for bit.
            for (lo, hi) in [(0, 3), (3, 21), (21, 40)] {
                assert!(a.process_block_within(&y[lo..hi], &v[lo..hi], &mut out[lo..hi], 1e9), "taps {taps} block {lo}..{hi}");
                s.process_block(&y[lo..hi], &v[lo..hi], &mut want[lo..hi]);
            }
            assert_eq!(out, want);
            // A bad value anywhere (history part or kernel part), or values whose
            // sum exceeds the bound: refused, state untouched.
            for (pos, bad, bound) in [(0, f64::NAN, 1e9), (1, f64::INFINITY, 1e9), (25, 2e9, 1e9), (30, 0.5, 10.0)] {
                let mut w = v.clone();
                w[pos] = bad;
                let mut c = a.clone();
                let mut scratch = vec![0.0; 40];
                assert!(!c.process_block_within(&y, &w, &mut scratch, bound), "taps {taps} pos {pos}");
                let (mut o1, mut o2) = (vec![0.0; 40], vec![0.0; 40]);
                c.process_block(&y, &v, &mut o1);
                a.clone().process_block(&y, &v, &mut o2);
                assert_eq!(o1, o2, "taps {taps}: state changed by a refused block");
            }
        }
    }

    #[test]
    fn extrapolator_rejects_bad_delay() {
        assert!(VelocityFir::extrapolator(0.0).is_err());
        assert!(VelocityFir::extrapolator(f64::NAN).is_err());
        let mut e = VelocityFir::extrapolator(0.2).unwrap();
        assert!((e.step(1.0, 2.0) - 1.4).abs() < 1e-15);
    }
}
