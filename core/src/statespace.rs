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

/// Increments per block of the integral's two-level sum (see [`Integral`]).
pub const INTEGRAL_BLOCK: usize = 32;

/// The running trapezoidal integral shared by both forms.
///
/// # Summation order and its rounding bound
/// Without a leak the increments `d(i) = T/2 [g(i) + g(i-1)]` are summed in
/// two levels, counted from the integral's (re)start: a running sum `R` of
/// the increments of the current block of [`INTEGRAL_BLOCK`] (= P) frames,
/// started at `-0.0` (an exact identity for addition), and a base `B`, the
/// integral at the close of the last full block (`integral_init` before):
/// `I(k) = B + R(k)`, and `B = I(k)` when a block closes. The blocks'
/// running sums are independent, so the block form
/// ([`StateSpaceCoeff::process_block`]) runs several at once (a serial sum
/// is one dependent add per frame, 4 cycles of latency), with the same
/// additions in the same order as `step`: the two stay bit for bit equal.
/// Every term of `I(k)` (k increments since the restart) goes through at
/// most `h = P - 1 + ceil(k / P)` rounded additions, so (Higham, *Accuracy
/// and Stability of Numerical Algorithms*, 2nd ed., Eq. (4.4), which holds
/// for any summation order)
///
/// ```text
/// |I_computed(k) - I_exact(k)| <= gamma_h (|integral_init| + sum_i |d(i)|),  gamma_h = h u / (1 - h u),  u = 2^-53
/// ```
///
/// for the computed increments `d(i)`, against `h = k` for the plain
/// recursion `I(k) = I(k-1) + d(k)`: an hour at 60 Hz has h <= 6,781
/// instead of 216,000 (`tests/integral_sum.rs` checks the bound against an
/// exactly rounded sum). With a leak (`integral_leak_s`) the recursion
/// `I(k) = a I(k-1) + d(k)` is kept as it is, one frame after the other.
#[derive(Debug, Clone)]
pub struct Integral {
    frame_s: f64,
    w_u: f64,
    w_y: f64,
    init: f64,
    /// I at the last frame.
    value: f64,
    /// I at the close of the last full block (without a leak).
    base: f64,
    /// Sum of the current block's increments, from -0.0 (without a leak).
    run: f64,
    /// Increments in the current block, 0..INTEGRAL_BLOCK.
    count: usize,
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
        Ok(Integral {
            frame_s,
            w_u,
            w_y,
            init,
            value: init,
            base: init,
            run: -0.0,
            count: 0,
            g_prev: 0.0,
            started: false,
            decay: 1.0,
            frozen: false,
        })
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
            let d = 0.5 * self.frame_s * (g + self.g_prev);
            if self.decay == 1.0 {
                self.run += d;
                self.value = self.base + self.run;
                self.count += 1;
                if self.count == INTEGRAL_BLOCK {
                    self.base = self.value;
                    self.run = -0.0;
                    self.count = 0;
                }
            } else {
                self.value = self.decay * self.value + d;
            }
        } else {
            self.value = self.init;
            self.base = self.init;
            self.run = -0.0;
            self.count = 0;
            self.started = true;
        }
        self.g_prev = g;
        self.value
    }

    /// Back to I = integral_init at the next sample.
    pub fn reset(&mut self) {
        self.value = self.init;
        self.base = self.init;
        self.run = -0.0;
        self.count = 0;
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
    /// [`StateSpaceCoeff::step`] frame by frame. Per pass over at most
    /// [`SS_BLOCK`] frames: the increments `T/2 (g(k) + g(k-1))` vectorize;
    /// the running sums of the integral's blocks (see [`Integral`]) run as
    /// up to eight independent chains at once (`block_sums`); the bases are
    /// added block by block (one dependent add per block), and the output
    /// `c0 y + c1 y' + c2 y'' + c3 u + c4 I`, summed left to right as in
    /// `step`, vectorizes again. Every addition is the one `step` makes, in
    /// its order. With a leak the recursion is one multiply-add per frame,
    /// after the vectorized parts. On x86-64 CPUs with AVX2 (detected at run
    /// time) the same code runs compiled for AVX2: four lanes instead of
    /// two, the same operations on each value (no fused multiply-add), so
    /// the same bits.
    pub fn process_block(&mut self, y: &[f64], dy: &[f64], ddy: &[f64], u: &[f64], out: &mut [f64]) {
        self.dispatch::<false>(y, dy, ddy, u, out);
    }

    /// [`StateSpaceCoeff::process_block`] with the input guard fused: runs the
    /// block and, in the same pass, proves every input within `max_abs` by
    /// the sum test of [`crate::filter`] (the rounded sum of non-negative
    /// terms is never below any of them; a NaN or an infinity fails it).
    /// False, with the state as before and `out` scratch, when the test
    /// fails (the caller then guards the block sample by sample).
    pub fn process_block_within(&mut self, y: &[f64], dy: &[f64], ddy: &[f64], u: &[f64], out: &mut [f64], max_abs: f64) -> bool {
        let saved = self.integral.clone();
        let total = self.dispatch::<true>(y, dy, ddy, u, out);
        // `!(sum <= max_abs)` is also true for a NaN sum.
        if !(total <= max_abs) {
            self.integral = saved;
            return false;
        }
        true
    }

    /// The block form compiled for AVX2 where the CPU has it, else for the
    /// baseline. With `GUARD`, returns `sum |x|` over the four inputs.
    #[inline]
    fn dispatch<const GUARD: bool>(&mut self, y: &[f64], dy: &[f64], ddy: &[f64], u: &[f64], out: &mut [f64]) -> f64 {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the function's only requirement is AVX2, and the CPU
            // has it (checked just above).
            #[allow(unsafe_code)]
            return unsafe { block_avx2::<GUARD>(self, y, dy, ddy, u, out) };
        }
        self.block::<GUARD>(y, dy, ddy, u, out)
    }

    /// The block form (see [`StateSpaceCoeff::process_block`]); inlined into
    /// both entry points of `dispatch`.
    #[inline(always)]
    fn block<const GUARD: bool>(&mut self, y: &[f64], dy: &[f64], ddy: &[f64], u: &[f64], out: &mut [f64]) -> f64 {
        let n = y.len();
        let (dy, ddy, u, out) = (&dy[..n], &ddy[..n], &u[..n], &mut out[..n]);
        let mut k0 = 0;
        // A fresh or disturbed integral starts (or freezes) on its first frame.
        while k0 < n && (self.integral.frozen || !self.integral.started) {
            out[k0] = self.step(y[k0], dy[k0], ddy[k0], u[k0]);
            k0 += 1;
        }
        let mut sum = 0.0;
        if GUARD && k0 > 0 {
            sum = guard_sum(&y[..k0], &dy[..k0], &ddy[..k0], &u[..k0]);
        }
        if self.integral.decay != 1.0 {
            self.leaky_block(&y[k0..], &dy[k0..], &ddy[k0..], &u[k0..], &mut out[k0..]);
            if GUARD {
                sum += guard_sum(&y[k0..], &dy[k0..], &ddy[k0..], &u[k0..]);
            }
            return sum;
        }
        let mut v = [0.0; SS_VBUF];
        while k0 < n {
            let k1 = (k0 + SS_BLOCK).min(n);
            sum += self.two_level_pass::<GUARD>(&y[k0..k1], &dy[k0..k1], &ddy[k0..k1], &u[k0..k1], &mut out[k0..k1], &mut v);
            k0 = k1;
        }
        sum
    }

    /// One pass of at most [`SS_BLOCK`] frames of a started, undisturbed,
    /// leak-free integral. `v` holds the increments at their positions in
    /// the integral's blocks: position `count + i` for frame i, the block's
    /// earlier positions and the last block's later ones padded with -0.0
    /// (x + -0.0 == x exactly, so a padded chain equals the unpadded one).
    #[inline(always)]
    fn two_level_pass<const GUARD: bool>(&mut self, ys: &[f64], dys: &[f64], ddys: &[f64], us: &[f64], os: &mut [f64], v: &mut [f64; SS_VBUF]) -> f64 {
        const P: usize = INTEGRAL_BLOCK;
        let m = ys.len();
        let (dys, ddys, us, os) = (&dys[..m], &ddys[..m], &us[..m], &mut os[..m]);
        let c = self.c;
        let it = &mut self.integral;
        let off = it.count;
        let total = off + m;
        let nb = total.div_ceil(P);
        let (w_u, w_y, half_t) = (it.w_u, it.w_y, 0.5 * it.frame_s);
        let v = &mut v[..nb * P];
        v[..off].fill(-0.0);
        v[total..].fill(-0.0);
        // The increments; g(k-1) is recomputed from the previous frame's
        // inputs (the same operations, so the same value as `g_prev`).
        let g0 = w_u * us[0] + w_y * ys[0];
        v[off] = half_t * (g0 + it.g_prev);
        for ((((d, &uk), &yk), &up), &yp) in v[off + 1..total].iter_mut().zip(&us[1..]).zip(&ys[1..]).zip(&us[..m - 1]).zip(&ys[..m - 1]) {
            *d = half_t * ((w_u * uk + w_y * yk) + (w_u * up + w_y * yp));
        }
        it.g_prev = w_u * us[m - 1] + w_y * ys[m - 1];
        // Running sums R of the blocks, eight, four, two and one at a time.
        let mut b = 0;
        while b < nb {
            let start = if b == 0 { it.run } else { -0.0 };
            let left = nb - b;
            let g = if left >= 8 { 8 } else if left >= 4 { 4 } else if left >= 2 { 2 } else { 1 };
            let blk = &mut v[b * P..(b + g) * P];
            match g {
                8 => block_sums::<8>(blk, start),
                4 => block_sums::<4>(blk, start),
                2 => block_sums::<2>(blk, start),
                _ => block_sums::<1>(blk, start),
            }
            b += g;
        }
        // The output block by block with I = B + R; a full block's last I
        // is the next block's base.
        let mut base = it.base;
        let mut value = base;
        for b in 0..nb {
            let (lo, hi) = ((b * P).max(off), ((b + 1) * P).min(total));
            let rs = &v[lo..hi];
            let (i0, i1) = (lo - off, hi - off);
            let (fo, fy, fd, fa, fu) = (&mut os[i0..i1], &ys[i0..i1], &dys[i0..i1], &ddys[i0..i1], &us[i0..i1]);
            for (((((o, &yk), &dk), &ak), &uk), &r) in fo.iter_mut().zip(fy).zip(fd).zip(fa).zip(fu).zip(rs) {
                *o = c[0] * yk + c[1] * dk + c[2] * ak + c[3] * uk + c[4] * (base + r);
            }
            value = base + v[hi - 1];
            if hi == (b + 1) * P {
                base = value;
            }
        }
        it.value = value;
        it.base = base;
        it.count = total % P;
        it.run = if it.count == 0 { -0.0 } else { v[total - 1] };
        // The guard's sum on the pass's inputs, in L1 by now.
        if GUARD {
            guard_sum(ys, dys, ddys, us)
        } else {
            0.0
        }
    }

    /// The block form with a leak: `I(k) = a I(k-1) + d(k)`, frame after
    /// frame, the memoryless part and the increments vectorized beside it.
    #[inline(always)]
    fn leaky_block(&mut self, y: &[f64], dy: &[f64], ddy: &[f64], u: &[f64], out: &mut [f64]) {
        let n = y.len();
        let (dy, ddy, u, out) = (&dy[..n], &ddy[..n], &u[..n], &mut out[..n]);
        let c = self.c;
        let it = &mut self.integral;
        let (w_u, w_y, half_t, decay) = (it.w_u, it.w_y, 0.5 * it.frame_s, it.decay);
        let (mut value, mut g_prev) = (it.value, it.g_prev);
        let mut inc = [0.0; SS_BLOCK];
        let mut k0 = 0;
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
            for (o, &d) in os.iter_mut().zip(inc.iter()) {
                value = decay * value + d;
                *o += c[4] * value;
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
/// live on the stack); the guarded blocks of [`crate::filter`] (256 frames)
/// take one pass.
pub const SS_BLOCK: usize = 256;

/// Positions of one pass: up to P - 1 before its first frame, rounded up to
/// whole blocks.
const SS_VBUF: usize = (INTEGRAL_BLOCK - 1 + SS_BLOCK).div_ceil(INTEGRAL_BLOCK) * INTEGRAL_BLOCK;

/// [`StateSpaceCoeff::block`] compiled for AVX2 (the same operations on
/// each value as the baseline build: results are bit for bit equal).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn block_avx2<const GUARD: bool>(f: &mut StateSpaceCoeff, y: &[f64], dy: &[f64], ddy: &[f64], u: &[f64], out: &mut [f64]) -> f64 {
    f.block::<GUARD>(y, dy, ddy, u, out)
}

/// `sum |x|` over the four inputs (the guard's sum test: the rounded sum
/// of non-negative terms, in any order, is never below any of them). The
/// four terms of a frame are added first (independent of the other
/// frames), then into 16 lanes: one dependent add per frame, spread over
/// enough chains that their latency overlaps.
#[inline(always)]
fn guard_sum(y: &[f64], dy: &[f64], ddy: &[f64], u: &[f64]) -> f64 {
    const L: usize = 16;
    let n = y.len();
    let (dy, ddy, u) = (&dy[..n], &ddy[..n], &u[..n]);
    let mut acc = [0.0f64; L];
    let q = n - n % L;
    let mut k = 0;
    while k < q {
        let (a, b, c, d) = (&y[k..k + L], &dy[k..k + L], &ddy[k..k + L], &u[k..k + L]);
        for j in 0..L {
            acc[j] += (a[j].abs() + b[j].abs()) + (c[j].abs() + d[j].abs());
        }
        k += L;
    }
    for k in q..n {
        acc[k - q] += (y[k].abs() + dy[k].abs()) + (ddy[k].abs() + u[k].abs());
    }
    // Lanes j and j + 2, + 4, ... first (vertical adds of adjacent pairs,
    // which keeps the vectorizer's lanes as they are), then the two halves.
    let mut t = [0.0f64; 2];
    for j in 0..2 {
        t[j] = ((acc[j] + acc[j + 2]) + (acc[j + 4] + acc[j + 6])) + ((acc[j + 8] + acc[j + 10]) + (acc[j + 12] + acc[j + 14]));
    }
    t[0] + t[1]
}

/// Running sums of `G` blocks of [`INTEGRAL_BLOCK`] values in place, the
/// first from `start`, the others from -0.0: G independent chains of
/// dependent adds, interleaved so that they overlap.
#[inline(always)]
fn block_sums<const G: usize>(v: &mut [f64], start: f64) {
    const P: usize = INTEGRAL_BLOCK;
    let v = &mut v[..G * P];
    let mut r = [-0.0f64; G];
    r[0] = start;
    for j in 0..P {
        for q in 0..G {
            r[q] += v[q * P + j];
            v[q * P + j] = r[q];
        }
    }
}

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

    /// SplitMix64 in [0, 1), for reproducible random records.
    struct Rng(u64);
    impl Rng {
        fn unit(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        }
        fn below(&mut self, n: usize) -> usize {
            (self.unit() * n as f64) as usize
        }
    }

    #[test]
    fn block_form_equals_step_on_random_records_on_both_builds() {
        // Random weights, init, leak on/off, random call lengths (shorter and
        // longer than SS_BLOCK and INTEGRAL_BLOCK), disturbances between
        // calls, signed zeros and exact zeros among the samples; the block
        // form (the AVX2 build where the CPU has it, and the baseline build
        // called directly) equals `step` bit for bit.
        let mut rng = Rng(7);
        for trial in 0..40 {
            let c = [rng.unit() - 0.5, rng.unit(), 0.1 * rng.unit(), rng.unit() - 0.5, 2.0 * rng.unit() - 1.0];
            let mut integ = Integral::new(0.001 + 0.05 * rng.unit(), 2.0 * rng.unit() - 1.0, rng.unit() - 0.5, 4.0 * rng.unit() - 2.0).unwrap();
            if trial % 3 == 1 {
                integ = integ.with_leak(0.1 + 3.0 * rng.unit()).unwrap();
            }
            let mut s = StateSpaceCoeff::new(&c, integ).unwrap();
            let (mut a, mut b) = (s.clone(), s.clone());
            let n = 200 + rng.below(3000);
            let mut sig = || -> Vec<f64> {
                (0..n)
                    .map(|_| match rng.below(40) {
                        0 => 0.0,
                        1 => -0.0,
                        _ => (rng.unit() - 0.5) * 10f64.powi(rng.below(7) as i32 - 3),
                    })
                    .collect()
            };
            let (y, dy, ddy, u) = (sig(), sig(), sig(), sig());
            let (mut oa, mut ob) = (vec![0.0; n], vec![0.0; n]);
            let mut disturbed = vec![false; n];
            let mut k0 = 0;
            while k0 < n {
                let span = [5, 40, 300, 700][rng.below(4)];
                let k1 = (k0 + 1 + rng.below(span)).min(n);
                if rng.below(5) == 0 {
                    disturbed[k0] = true;
                    a.disturb();
                    b.disturb();
                }
                a.process_block(&y[k0..k1], &dy[k0..k1], &ddy[k0..k1], &u[k0..k1], &mut oa[k0..k1]);
                b.block::<false>(&y[k0..k1], &dy[k0..k1], &ddy[k0..k1], &u[k0..k1], &mut ob[k0..k1]);
                k0 = k1;
            }
            for k in 0..n {
                if disturbed[k] {
                    s.disturb();
                }
                let want = s.step(y[k], dy[k], ddy[k], u[k]);
                assert_eq!(oa[k].to_bits(), want.to_bits(), "trial {trial}, frame {k}: dispatched block form");
                assert_eq!(ob[k].to_bits(), want.to_bits(), "trial {trial}, frame {k}: baseline block form");
            }
        }
    }

    #[test]
    fn fused_guard_refuses_a_bad_block_and_keeps_the_state() {
        let c = [0.979, 0.19, 0.0127, 0.0103, 0.033];
        let mut a = StateSpaceCoeff::new(&c, Integral::new(1.0 / 60.0, 0.7, -0.3, 0.25).unwrap()).unwrap();
        let n = 300;
        let sig = |f: f64| (0..n).map(|k| (k as f64 * f).sin() * 1.3 + 0.2).collect::<Vec<f64>>();
        let (y, dy, ddy, u) = (sig(0.05), sig(0.11), sig(0.31), sig(0.07));
        let mut out = vec![0.0; n];
        assert!(a.process_block_within(&y[..100], &dy[..100], &ddy[..100], &u[..100], &mut out[..100], 1e9));
        // A NaN, an infinity or a value beyond the bound in any input, in the
        // first frame, a partial block or the last frame: refused, and the
        // next block runs as if the refused one had never been offered.
        for (input, pos, bad, bound) in [(0, 100, f64::NAN, 1e9), (1, 157, f64::INFINITY, 1e9), (2, 299, -2e9, 1e9), (3, 200, 0.5, 10.0)] {
            let mut sigs = [y.clone(), dy.clone(), ddy.clone(), u.clone()];
            sigs[input][pos] = bad;
            let mut b = a.clone();
            let mut scratch = vec![0.0; n];
            assert!(!b.process_block_within(&sigs[0][100..], &sigs[1][100..], &sigs[2][100..], &sigs[3][100..], &mut scratch[100..], bound), "input {input} pos {pos}");
            let (mut o1, mut o2) = (vec![0.0; n], vec![0.0; n]);
            b.process_block(&y[100..], &dy[100..], &ddy[100..], &u[100..], &mut o1[100..]);
            a.clone().process_block(&y[100..], &dy[100..], &ddy[100..], &u[100..], &mut o2[100..]);
            assert_eq!(o1, o2, "input {input}: state changed by a refused block");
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
