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

/// Increments per block of the integral's sum (see [`Integral`]).
pub const INTEGRAL_BLOCK: usize = 32;

/// Increments per chunk of the integral's sum (see [`Integral`]); the
/// block form's vector width.
pub const INTEGRAL_CHUNK: usize = 4;

/// The running trapezoidal integral shared by both forms.
///
/// # The increment
/// `d(k) = T/2 [g(k) + g(k-1)]` with `g = w_u u + w_y y`, and `g = w_u u`
/// when `w_y == 0` (the report's `x4 = b0 integral(u)` of Eq. (4.33); this
/// changes at most the sign of a zero).
///
/// # Summation order and its rounding bound
/// Without a leak the increments are summed in three levels, counted from
/// the integral's (re)start:
/// - chunks of [`INTEGRAL_CHUNK`] (= 4) increments `x0..x3`, whose running
///   sums are formed as a log-step scan: `t0 = x0`, `t1 = x1 + x0`,
///   `t2 = (x2 + x1) + x0`, `t3 = (x3 + x2) + (x1 + x0)` (two additions per
///   value; the vector form computes all four at once with two shifted
///   adds);
/// - within a block of [`INTEGRAL_BLOCK`] (= 32) frames, a carry `C` (the
///   block's sum at the close of the last chunk, `-0.0` at the block's
///   start, an exact identity for addition): `R(k) = C + t_q`, and
///   `C = R(k)` at a chunk's close;
/// - a base `B`, the integral at the close of the last full block
///   (`integral_init` before): `I(k) = B + R(k)`, and `B = I(k)` when a
///   block closes.
///
/// `step` forms exactly these sums frame by frame (it keeps the chunk's
/// earlier increments), and the block form
/// ([`StateSpaceCoeff::process_block`]) forms them four frames at a time,
/// with the same additions on the same operands: the two stay bit for bit
/// equal. Every increment of `I(k)` (k increments since the restart) goes
/// through at most 2 additions in its chunk, 7 in the carry, 1 into `R`
/// and `ceil(k / 32)` into the base, `h = 10 + ceil(k / 32)` rounded
/// additions in all, so (Higham, *Accuracy and Stability of Numerical
/// Algorithms*, 2nd ed., Eq. (4.4), which holds for any summation order)
///
/// ```text
/// |I_computed(k) - I_exact(k)| <= gamma_h (|integral_init| + sum_i |d(i)|),  gamma_h = h u / (1 - h u),  u = 2^-53
/// ```
///
/// for the computed increments `d(i)`, against `h = k` for the plain
/// recursion `I(k) = I(k-1) + d(k)`: an hour at 60 Hz has h <= 6,760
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
    /// The current block's sum at the close of its last chunk, from -0.0.
    carry: f64,
    /// The current chunk's increments x0, x1, x2 and x1 + x0.
    x: [f64; 3],
    x10: f64,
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
            carry: -0.0,
            x: [0.0; 3],
            x10: 0.0,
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

    /// g(k) (see [`Integral`]).
    #[inline(always)]
    fn g(&self, y: f64, u: f64) -> f64 {
        if self.w_y == 0.0 {
            self.w_u * u
        } else {
            self.w_u * u + self.w_y * y
        }
    }

    /// Advance one frame and return I(k).
    #[inline]
    pub fn step(&mut self, y: f64, u: f64) -> f64 {
        if self.frozen {
            self.frozen = false;
            self.started = false;
            return self.value;
        }
        let g = self.g(y, u);
        if self.started {
            let d = 0.5 * self.frame_s * (g + self.g_prev);
            if self.decay == 1.0 {
                // The chunk's scan (see the type's docs), lane q = count % 4.
                let t = match self.count % INTEGRAL_CHUNK {
                    0 => {
                        self.x[0] = d;
                        d
                    }
                    1 => {
                        self.x[1] = d;
                        self.x10 = d + self.x[0];
                        self.x10
                    }
                    2 => {
                        self.x[2] = d;
                        (d + self.x[1]) + self.x[0]
                    }
                    _ => (d + self.x[2]) + self.x10,
                };
                let r = self.carry + t;
                self.value = self.base + r;
                self.count += 1;
                if self.count == INTEGRAL_BLOCK {
                    self.base = self.value;
                    self.carry = -0.0;
                    self.count = 0;
                } else if self.count.is_multiple_of(INTEGRAL_CHUNK) {
                    self.carry = r;
                }
            } else {
                self.value = self.decay * self.value + d;
            }
        } else {
            self.value = self.init;
            self.base = self.init;
            self.carry = -0.0;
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
        self.carry = -0.0;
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

    /// One frame: `c0 y + c1 y' + c2 y'' + c3 u + c4 I`, summed left to
    /// right with each product fused into its addition (`mul_add`, one
    /// rounding per term; the same bits on every platform, as IEEE 754
    /// fixes the fused multiply-add).
    #[inline]
    pub fn step(&mut self, y: f64, dy: f64, ddy: f64, u: f64) -> f64 {
        let i = self.integral.step(y, u);
        output(&self.c, y, dy, ddy, u, i)
    }

    /// Many frames of clean input at once, bit for bit equal to
    /// [`StateSpaceCoeff::step`] frame by frame: four frames at a time (a
    /// chunk of the integral, see [`Integral`]), the increments, the chunk's
    /// scan (two shifted adds), the carry and base and the output computed
    /// for the four frames together, with the additions `step` makes on the
    /// same operands. The frames before the first whole chunk and after the
    /// last are stepped; so is everything with a leak (its recursion is one
    /// dependent multiply-add per frame). On x86-64 CPUs with AVX2 and FMA
    /// (detected at run time) the same code runs compiled for them (a chunk
    /// is one vector register; a fused multiply-add is one instruction
    /// instead of a call); the bits are the same.
    pub fn process_block(&mut self, y: &[f64], dy: &[f64], ddy: &[f64], u: &[f64], out: &mut [f64]) {
        self.dispatch::<false>(y, dy, ddy, u, out);
    }

    /// [`StateSpaceCoeff::process_block`] with the input guard fused: runs the
    /// block and, in the same pass, proves every input within `max_abs` by a
    /// sum of squares, one fused multiply-add per value (see
    /// [`square_bound`]). False, with the state as before and `out` scratch,
    /// when the test fails (the caller then guards the block sample by
    /// sample, which decides exactly; the test may refuse a clean block
    /// whose values come within a few ulps of `max_abs` or beyond 1e154,
    /// never pass a bad one).
    pub fn process_block_within(&mut self, y: &[f64], dy: &[f64], ddy: &[f64], u: &[f64], out: &mut [f64], max_abs: f64) -> bool {
        let saved = self.integral.clone();
        let total = self.dispatch::<true>(y, dy, ddy, u, out);
        // `!(sum <= bound)` is also true for a NaN sum.
        if !(total <= square_bound(max_abs)) {
            self.integral = saved;
            return false;
        }
        true
    }

    /// The block form compiled for AVX2 and FMA where the CPU has them, else
    /// for the baseline. With `GUARD`, returns `sum x^2` over the four inputs.
    #[inline]
    fn dispatch<const GUARD: bool>(&mut self, y: &[f64], dy: &[f64], ddy: &[f64], u: &[f64], out: &mut [f64]) -> f64 {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: the function's only requirements are AVX2 and FMA, and
            // the CPU has both (checked just above).
            #[allow(unsafe_code)]
            return unsafe { block_avx2::<GUARD>(self, y, dy, ddy, u, out) };
        }
        self.block::<GUARD>(y, dy, ddy, u, out)
    }

    /// The block form for the baseline (see [`StateSpaceCoeff::process_block`]).
    #[inline(always)]
    fn block<const GUARD: bool>(&mut self, y: &[f64], dy: &[f64], ddy: &[f64], u: &[f64], out: &mut [f64]) -> f64 {
        let (head, whole) = self.head(y, dy, ddy, u, out);
        let mut sum = 0.0;
        if head < whole {
            let (ys, ds, as_, us, os) = (&y[..whole], &dy[..whole], &ddy[..whole], &u[..whole], &mut out[..whole]);
            sum = match (self.integral.w_y == 0.0, self.integral.decay == 1.0) {
                (true, true) => self.chunks::<GUARD, false, false>(ys, ds, as_, us, os, head),
                (false, true) => self.chunks::<GUARD, true, false>(ys, ds, as_, us, os, head),
                (true, false) => self.chunks::<GUARD, false, true>(ys, ds, as_, us, os, head),
                (false, false) => self.chunks::<GUARD, true, true>(ys, ds, as_, us, os, head),
            };
        }
        sum + self.tail::<GUARD>(y, dy, ddy, u, out, head, whole)
    }

    /// Steps the frames before the first chunk: a disturbed integral's
    /// first frame (it freezes) and a fresh one's (it starts), then, without
    /// a leak, the frames up to a chunk's start, at least one. Returns that
    /// count and the end of the last whole chunk after it.
    #[inline(always)]
    fn head(&mut self, y: &[f64], dy: &[f64], ddy: &[f64], u: &[f64], out: &mut [f64]) -> (usize, usize) {
        const Q: usize = INTEGRAL_CHUNK;
        let n = y.len();
        let (dy, ddy, u, out) = (&dy[..n], &ddy[..n], &u[..n], &mut out[..n]);
        let it = &self.integral;
        let restart = if it.frozen { 2 } else { usize::from(!it.started) };
        let head = if it.decay != 1.0 {
            restart.min(n)
        } else {
            let count = if restart > 0 { 0 } else { it.count };
            // At least one frame, so that the chunks find the previous
            // frame's input in the slice (a call that starts on a chunk's
            // start steps its first chunk).
            let to_chunk = (Q - count % Q) % Q;
            (restart + if restart + to_chunk == 0 { Q } else { to_chunk }).min(n)
        };
        for k in 0..head {
            out[k] = self.step(y[k], dy[k], ddy[k], u[k]);
        }
        (head, head + (n - head) / Q * Q)
    }

    /// Steps the frames after the last whole chunk; with `GUARD`, returns
    /// `sum x^2` over the inputs of the stepped frames (head and tail).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn tail<const GUARD: bool>(&mut self, y: &[f64], dy: &[f64], ddy: &[f64], u: &[f64], out: &mut [f64], head: usize, whole: usize) -> f64 {
        let n = y.len();
        let (dy, ddy, u, out) = (&dy[..n], &ddy[..n], &u[..n], &mut out[..n]);
        let t = whole.max(head);
        for k in t..n {
            out[k] = self.step(y[k], dy[k], ddy[k], u[k]);
        }
        if GUARD {
            guard_sum(&y[..head], &dy[..head], &ddy[..head], &u[..head]) + guard_sum(&y[t..], &dy[t..], &ddy[t..], &u[t..])
        } else {
            0.0
        }
    }

    /// Frames `k0..` (whole chunks; k0 at a chunk's start unless `LEAK`) of
    /// a started, undisturbed integral, four at a time. `WY`: g has its `y`
    /// term (`w_y != 0`). `LEAK`: the recursion `I = a I + d`,
    /// frame after frame, instead of the scan. With `GUARD`, returns
    /// `sum x^2` over the four inputs of these frames.
    #[inline(always)]
    fn chunks<const GUARD: bool, const WY: bool, const LEAK: bool>(&mut self, y: &[f64], dy: &[f64], ddy: &[f64], u: &[f64], out: &mut [f64], k0: usize) -> f64 {
        const Q: usize = INTEGRAL_CHUNK;
        let n = y.len();
        let (dy, ddy, u, out) = (&dy[..n], &ddy[..n], &u[..n], &mut out[..n]);
        let c = self.c;
        let it = &mut self.integral;
        let (w_u, w_y, half_t, decay) = (it.w_u, it.w_y, 0.5 * it.frame_s, it.decay);
        let (mut base, mut carry, mut count) = (it.base, it.carry, it.count);
        let mut value = it.value;
        let mut acc = [0.0f64; Q];
        // The previous frame's g: the state's at the slice's start.
        let mut gp = it.g_prev;
        let mut k = k0;
        while k < n {
            let (yk, dk, ak, uk) = (&y[k..k + Q], &dy[k..k + Q], &ddy[k..k + Q], &u[k..k + Q]);
            let mut g = [0.0; Q];
            for j in 0..Q {
                g[j] = if WY { w_u * uk[j] + w_y * yk[j] } else { w_u * uk[j] };
            }
            let gsh = [gp, g[0], g[1], g[2]];
            let mut x = [0.0; Q];
            for j in 0..Q {
                x[j] = half_t * (g[j] + gsh[j]);
            }
            // The scan: s1 = x + [-0, x0, x1, x2], t = s1 + [-0, -0, s1_0, s1_1]
            // (x + -0.0 == x exactly).
            let s1 = [x[0] + -0.0, x[1] + x[0], x[2] + x[1], x[3] + x[2]];
            let t = [s1[0] + -0.0, s1[1] + -0.0, s1[2] + s1[0], s1[3] + s1[1]];
            let mut i = [0.0; Q];
            if LEAK {
                for j in 0..Q {
                    value = decay * value + x[j];
                    i[j] = value;
                }
            } else {
                for j in 0..Q {
                    i[j] = base + (carry + t[j]);
                }
            }
            let o = &mut out[k..k + Q];
            for j in 0..Q {
                o[j] = output(&c, yk[j], dk[j], ak[j], uk[j], i[j]);
            }
            if GUARD {
                for j in 0..Q {
                    acc[j] += (yk[j] * yk[j] + dk[j] * dk[j]) + (ak[j] * ak[j] + uk[j] * uk[j]);
                }
            }
            if !LEAK {
                value = i[Q - 1];
                count += Q;
                if count == INTEGRAL_BLOCK {
                    (base, carry, count) = (value, -0.0, 0);
                } else {
                    carry += t[Q - 1];
                }
            }
            gp = g[Q - 1];
            k += Q;
        }
        (it.base, it.carry, it.count, it.value) = (base, carry, count, value);
        it.g_prev = gp;
        (acc[0] + acc[1]) + (acc[2] + acc[3])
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

/// `c0 y + c1 y' + c2 y'' + c3 u + c4 I`, left to right, each product fused
/// into its addition (also the scheduled form's, `crate::scheduled`).
#[inline(always)]
pub(crate) fn output(c: &[f64; N_REGRESSORS], y: f64, dy: f64, ddy: f64, u: f64, i: f64) -> f64 {
    c[4].mul_add(i, c[3].mul_add(u, c[2].mul_add(ddy, c[1].mul_add(dy, c[0] * y))))
}

/// The block form for AVX2 and FMA: [`StateSpaceCoeff::block`] with the
/// leak-free chunks in vector registers ([`chunks_avx2`]); the bits are
/// those of the baseline build.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn block_avx2<const GUARD: bool>(f: &mut StateSpaceCoeff, y: &[f64], dy: &[f64], ddy: &[f64], u: &[f64], out: &mut [f64]) -> f64 {
    let (head, whole) = f.head(y, dy, ddy, u, out);
    let mut sum = 0.0;
    if head < whole {
        let (ys, ds, as_, us, os) = (&y[..whole], &dy[..whole], &ddy[..whole], &u[..whole], &mut out[..whole]);
        sum = match (f.integral.w_y == 0.0, f.integral.decay == 1.0) {
            (true, true) if f.integral.w_u == 1.0 => chunks_avx2::<GUARD, false, true>(f, ys, ds, as_, us, os, head),
            (true, true) => chunks_avx2::<GUARD, false, false>(f, ys, ds, as_, us, os, head),
            (false, true) => chunks_avx2::<GUARD, true, false>(f, ys, ds, as_, us, os, head),
            // The leak's recursion is serial: the portable form, compiled here.
            (true, false) => f.chunks::<GUARD, false, true>(ys, ds, as_, us, os, head),
            (false, false) => f.chunks::<GUARD, true, true>(ys, ds, as_, us, os, head),
        };
    }
    sum + f.tail::<GUARD>(y, dy, ddy, u, out, head, whole)
}

/// [`StateSpaceCoeff::chunks`] without a leak, one chunk per AVX2 register:
/// the same operations on the same operands, lane by lane (`x + -0.0 == x`
/// exactly, so the shifted-in lanes of the scan change nothing), so the
/// same bits. `k0` is at a chunk's start. Without a `y` term, g(k-1) is
/// `w_u` times u loaded one frame back (the same product as g's), and with
/// the default weights (`UNIT`: w_u = 1, w_y = 0) g is u itself (`1 u` is
/// exact), so neither takes a multiply or a shuffle; with a `y` term g is
/// rotated one lane instead.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
fn chunks_avx2<const GUARD: bool, const WY: bool, const UNIT: bool>(f: &mut StateSpaceCoeff, y: &[f64], dy: &[f64], ddy: &[f64], u: &[f64], out: &mut [f64], k0: usize) -> f64 {
    use std::arch::x86_64::*;
    #[inline]
    #[target_feature(enable = "avx2")]
    fn load(x: &[f64; 4]) -> __m256d {
        _mm256_setr_pd(x[0], x[1], x[2], x[3])
    }
    let n = y.len();
    let (dy, ddy, u, out) = (&dy[..n], &ddy[..n], &u[..n], &mut out[..n]);
    let (yc, _) = y[k0..].as_chunks::<4>();
    let (dc, _) = dy[k0..].as_chunks::<4>();
    let (ac, _) = ddy[k0..].as_chunks::<4>();
    let (uc, _) = u[k0..].as_chunks::<4>();
    let (oc, _) = out[k0..].as_chunks_mut::<4>();
    let c = f.c;
    let it = &mut f.integral;
    let nz = _mm256_set1_pd(-0.0);
    let (c0, c1, c2, c3, c4) = (_mm256_set1_pd(c[0]), _mm256_set1_pd(c[1]), _mm256_set1_pd(c[2]), _mm256_set1_pd(c[3]), _mm256_set1_pd(c[4]));
    let (w_u, w_y, half_t) = (_mm256_set1_pd(it.w_u), _mm256_set1_pd(it.w_y), _mm256_set1_pd(0.5 * it.frame_s));
    let (mut base, mut carry, mut count) = (_mm256_set1_pd(it.base), _mm256_set1_pd(it.carry), it.count);
    let mut i = _mm256_set1_pd(it.value);
    // The guard's sums of squares, two chains of two fused multiply-adds.
    let (mut acc_1, mut acc_2) = (_mm256_setzero_pd(), _mm256_setzero_pd());
    // With a y term, g rotated, [g3, g0, g1, g2]; lane 0 of the previous
    // chunk's is the previous frame's g (the state's before the first chunk).
    let mut g_rot = _mm256_set1_pd(it.g_prev);
    let nc = yc.len();
    let (dc, ac, uc, oc) = (&dc[..nc], &ac[..nc], &uc[..nc], &mut oc[..nc]);
    // Without it, chunk m's u one frame back, u[k0 + 4m - 1..]: `head`
    // steps at least one frame, so k0 >= 1.
    let (u_back, _) = u[k0 - 1..].as_chunks::<4>();
    let u_back = &u_back[..nc];
    let g_of = |v: __m256d| if UNIT { v } else { _mm256_mul_pd(w_u, v) };
    // One chunk: its output and guard terms; evaluates to its scan t.
    macro_rules! chunk {
        ($m:expr) => {{
            let m = $m;
            let (yv, dv, av, uv) = (load(&yc[m]), load(&dc[m]), load(&ac[m]), load(&uc[m]));
            // g and the previous frames' g, [g(-1), g0, g1, g2].
            let (g, gp) = if WY {
                let g = _mm256_add_pd(_mm256_mul_pd(w_u, uv), _mm256_mul_pd(w_y, yv));
                let gr = _mm256_permute4x64_pd::<0x93>(g);
                let gp = _mm256_blend_pd::<0b0001>(gr, g_rot);
                g_rot = gr;
                (g, gp)
            } else {
                (g_of(uv), g_of(load(&u_back[m])))
            };
            let x = _mm256_mul_pd(half_t, _mm256_add_pd(g, gp));
            // The scan: s1 = x + [-0, x0, x1, x2], t = s1 + [-0, -0, s1_0, s1_1].
            let s1 = _mm256_add_pd(x, _mm256_blend_pd::<0b0001>(_mm256_permute4x64_pd::<0x90>(x), nz));
            let t = _mm256_add_pd(s1, _mm256_permute2f128_pd::<0x02>(s1, nz));
            i = _mm256_add_pd(base, _mm256_add_pd(carry, t));
            let ov = _mm256_fmadd_pd(c4, i, _mm256_fmadd_pd(c3, uv, _mm256_fmadd_pd(c2, av, _mm256_fmadd_pd(c1, dv, _mm256_mul_pd(c0, yv)))));
            // SAFETY: `oc[m]` is four f64 to write.
            #[allow(unsafe_code)]
            unsafe {
                _mm256_storeu_pd(oc[m].as_mut_ptr(), ov)
            };
            if GUARD {
                acc_1 = _mm256_fmadd_pd(dv, dv, _mm256_fmadd_pd(yv, yv, acc_1));
                acc_2 = _mm256_fmadd_pd(uv, uv, _mm256_fmadd_pd(av, av, acc_2));
            }
            t
        }};
    }
    // A chunk anywhere in a block: the carry, or at the block's close the
    // base, follows it.
    macro_rules! counted_chunk {
        ($m:expr) => {{
            let t = chunk!($m);
            count += 4;
            if count == INTEGRAL_BLOCK {
                (base, carry, count) = (_mm256_permute4x64_pd::<0xFF>(i), nz, 0);
            } else {
                carry = _mm256_add_pd(carry, _mm256_permute4x64_pd::<0xFF>(t));
            }
        }};
    }
    const PER_BLOCK: usize = INTEGRAL_BLOCK / 4;
    let mut m = 0;
    while m < nc && count != 0 {
        counted_chunk!(m);
        m += 1;
    }
    // Whole blocks (count is 0 here and after each).
    while m + PER_BLOCK <= nc {
        for j in 0..PER_BLOCK - 1 {
            let t = chunk!(m + j);
            carry = _mm256_add_pd(carry, _mm256_permute4x64_pd::<0xFF>(t));
        }
        chunk!(m + PER_BLOCK - 1);
        (base, carry) = (_mm256_permute4x64_pd::<0xFF>(i), nz);
        m += PER_BLOCK;
    }
    while m < nc {
        counted_chunk!(m);
        m += 1;
    }
    it.base = _mm256_cvtsd_f64(base);
    it.carry = _mm256_cvtsd_f64(carry);
    it.count = count;
    it.value = _mm256_cvtsd_f64(_mm256_permute4x64_pd::<0xFF>(i));
    it.g_prev = if WY {
        _mm256_cvtsd_f64(g_rot)
    } else if UNIT {
        u[n - 1]
    } else {
        it.w_u * u[n - 1]
    };
    let acc = _mm256_add_pd(acc_1, acc_2);
    let lo = _mm256_castpd256_pd128(acc);
    let hi = _mm256_extractf128_pd::<1>(acc);
    let pair = _mm_add_pd(lo, hi);
    _mm_cvtsd_f64(_mm_add_sd(pair, _mm_unpackhi_pd(pair, pair)))
}

/// `sum x^2` over the four inputs of a few frames (see [`square_bound`]).
#[inline(always)]
fn guard_sum(y: &[f64], dy: &[f64], ddy: &[f64], u: &[f64]) -> f64 {
    let n = y.len();
    let (dy, ddy, u) = (&dy[..n], &ddy[..n], &u[..n]);
    let mut acc = 0.0;
    for k in 0..n {
        acc += (y[k] * y[k] + dy[k] * dy[k]) + (ddy[k] * ddy[k] + u[k] * u[k]);
    }
    acc
}

/// The fused guard's bound T on `S`, the computed sum of the squares of a
/// block's inputs: `S <= T` proves every `|x| < max_abs` (M). Why: the
/// terms are non-negative and rounding is monotone, so S is at least every
/// computed square, `fl(x^2) >= x^2 (1 - u)` (u = 2^-53; squares in the
/// normal range), and `T = fl(fl(M M) (1 - 2^-50)) <= M^2 (1 + u)^2 (1 -
/// 2^-50) < M^2 (1 - u)`, so `x^2 <= S / (1 - u) < M^2`. A NaN or an
/// infinity makes S NaN or infinite and fails (T is capped at the largest
/// finite value); so does a square that overflows (|x| > 1.3e154: the block
/// is then guarded sample by sample). A square that underflows belongs to
/// an |x| below 1.5e-154, within any M >= 1e-100; below that M the test is
/// off (T = -1, every block guarded sample by sample). One fused
/// multiply-add per value instead of an absolute value and an addition.
#[inline]
pub(crate) fn square_bound(max_abs: f64) -> f64 {
    if !(max_abs >= 1e-100) {
        return -1.0;
    }
    ((max_abs * max_abs) * (1.0 - 2f64.powi(-50))).min(f64::MAX)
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
#[path = "../tests/common/rng.rs"]
mod test_rng;

#[cfg(test)]
mod tests {
    use super::test_rng::Rng;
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
    fn block_form_equals_step_on_random_records_on_both_builds() {
        // Random weights, init, leak on/off, random call lengths (shorter and
        // longer than SS_BLOCK and INTEGRAL_BLOCK), disturbances between
        // calls, signed zeros and exact zeros among the samples; the block
        // form (the AVX2 build where the CPU has it, and the baseline build
        // called directly) equals `step` bit for bit.
        let mut rng = Rng(7);
        for trial in 0..60 {
            let c = [rng.unit() - 0.5, rng.unit(), 0.1 * rng.unit(), rng.unit() - 0.5, 2.0 * rng.unit() - 1.0];
            // Every third record without a y term, every sixth with the
            // default weights (1, 0): the block form's three ways to g(k-1).
            let w_u = if trial % 6 == 0 { 1.0 } else { 2.0 * rng.unit() - 1.0 };
            let w_y = if trial % 3 == 0 { 0.0 } else { rng.unit() - 0.5 };
            let mut integ = Integral::new(0.001 + 0.05 * rng.unit(), w_u, w_y, 4.0 * rng.unit() - 2.0).unwrap();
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
    fn the_square_bound_refuses_every_value_beyond_max_abs() {
        // The float just above M (and its negative), alone in a block or
        // beside zeros, never passes; M itself may be refused (the block is
        // then guarded sample by sample); a value a little below M passes.
        let mut rng = Rng(3);
        for trial in 0..20_000 {
            let m = 10f64.powf(-99.0 + 252.0 * rng.unit()) * (1.0 + rng.unit());
            let t = square_bound(m);
            let above = f64::from_bits(m.to_bits() + 1 + rng.below(3) as u64);
            for x in [above, -above] {
                assert!(!(x.mul_add(x, 0.0) <= t), "trial {trial}: {x:e} passed the bound of {m:e}");
                assert!(!(x * x + 0.0 <= t), "trial {trial}: {x:e} passed the bound of {m:e} (baseline sum)");
            }
            let inside = m * (1.0 - 1e-12);
            assert!(inside.mul_add(inside, 0.0) <= t, "trial {trial}: {inside:e} refused by the bound of {m:e}");
        }
        // Non-finite sums fail; an M too small for the test turns it off; a
        // huge M is capped so that an infinite square fails.
        let t = square_bound(1e9);
        // (black_box: a NaN literal in a comparison is a lint of its own.)
        assert!(!(std::hint::black_box(f64::NAN) <= t) && !(f64::INFINITY <= t));
        assert_eq!(square_bound(1e-101), -1.0);
        assert_eq!(square_bound(f64::NAN), -1.0);
        assert_eq!(square_bound(1e300), f64::MAX);
        assert!(!(f64::INFINITY <= square_bound(1e300)));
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
