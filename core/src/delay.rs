//! Delay lines: the integer-frame delay of Eq. (2.5) and a fractional delay by
//! linear interpolation. (The discrete Pade fractional delay, Eqs. (2.7)-(2.8),
//! is an [`crate::iir::Iir`].)

use crate::error::{Error, Result};

/// Largest delay, in frames, a delay line accepts (about 18 minutes at 60 Hz).
pub const MAX_DELAY_FRAMES: usize = 1 << 16;

/// `y(k) = x(k - n)`, Eq. (2.5). The history is primed with the first sample,
/// so the line starts as if the input had been constant before.
#[derive(Debug, Clone)]
pub struct DelayLine {
    buf: Vec<f64>,
    head: usize,
    primed: bool,
}

impl DelayLine {
    /// A delay of `frames` whole frames (0 passes the input through).
    pub fn new(frames: usize) -> Result<Self> {
        if frames > MAX_DELAY_FRAMES {
            return Err(Error::param("frames", format!("{frames} exceeds the maximum {MAX_DELAY_FRAMES}")));
        }
        Ok(DelayLine { buf: vec![0.0; frames + 1], head: 0, primed: false })
    }

    /// The delay in frames.
    pub fn frames(&self) -> usize {
        self.buf.len() - 1
    }

    /// Push `x` and return the sample `frames` steps old.
    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        if !self.primed {
            self.buf.fill(x);
            self.primed = true;
        }
        self.buf[self.head] = x;
        self.head += 1;
        if self.head == self.buf.len() {
            self.head = 0;
        }
        // After the increment, `head` points at the oldest sample.
        self.buf[self.head]
    }

    /// Many samples at once: after the first `frames` outputs (from the
    /// history) the output is the input shifted, a plain copy.
    pub fn process_block(&mut self, x: &[f64], out: &mut [f64]) {
        let n = x.len();
        let f = self.frames();
        let head = f.min(n);
        let write = !out.is_empty();
        for k in 0..head {
            let y = self.step(x[k]);
            if write {
                out[k] = y;
            }
        }
        if n > f {
            if write {
                out[f..].copy_from_slice(&x[..n - f]);
            }
            // The ring holds the last f+1 inputs, oldest at `head` = 0.
            self.buf.copy_from_slice(&x[n - 1 - f..]);
            self.head = 0;
        }
    }

    /// The sample `lag` frames old (0 = the newest) without pushing; `lag`
    /// must not exceed [`DelayLine::frames`].
    #[inline]
    pub fn lagged(&self, lag: usize) -> f64 {
        let n = self.buf.len();
        self.buf[(self.head + n - 1 - lag) % n]
    }

    /// Bytes of heap this line holds (its ring).
    pub fn heap_bytes(&self) -> usize {
        self.buf.len() * std::mem::size_of::<f64>()
    }

    /// Forget the history.
    pub fn reset(&mut self) {
        self.buf.fill(0.0);
        self.head = 0;
        self.primed = false;
    }
}

/// Delay of a non-integer number of frames `d = n + f` by linear interpolation:
/// `y(k) = (1 - f) x(k - n) + f x(k - n - 1)`.
#[derive(Debug, Clone)]
pub struct LinearFractionalDelay {
    line: DelayLine,
    whole: usize,
    frac: f64,
}

impl LinearFractionalDelay {
    /// `0 <= delay_frames < MAX_DELAY_FRAMES`, finite (the line keeps one
    /// sample more than the whole part, so the bound is strict).
    pub fn new(delay_frames: f64) -> Result<Self> {
        if !delay_frames.is_finite() || delay_frames < 0.0 {
            return Err(Error::param("delay_frames", format!("must be finite and >= 0, got {delay_frames}")));
        }
        if delay_frames >= MAX_DELAY_FRAMES as f64 {
            return Err(Error::param("delay_frames", format!("{delay_frames} must be below the maximum {MAX_DELAY_FRAMES}")));
        }
        let whole = delay_frames.floor() as usize;
        let frac = delay_frames - whole as f64;
        Ok(LinearFractionalDelay { line: DelayLine::new(whole + 1)?, whole, frac })
    }

    /// One sample.
    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        self.line.step(x);
        (1.0 - self.frac) * self.line.lagged(self.whole) + self.frac * self.line.lagged(self.whole + 1)
    }

    /// Many samples at once; equal to [`LinearFractionalDelay::step`] in a loop.
    pub fn process_block(&mut self, x: &[f64], out: &mut [f64]) {
        let n = x.len();
        let d = self.whole + 1; // the older of the two taps
        let head = d.min(n);
        for k in 0..head {
            out[k] = self.step(x[k]);
        }
        if n > d {
            let (a, f) = (1.0 - self.frac, self.frac);
            // out[k] = a x[k - whole] + f x[k - d] for k in d..n, over zipped
            // slices (no bounds checks, so it vectorizes).
            for ((o, &x1), &x2) in out[d..n].iter_mut().zip(&x[d - self.whole..n - self.whole]).zip(&x[..n - d]) {
                *o = a * x1 + f * x2;
            }
            self.line.process_block(&x[head..], &mut []);
        }
    }

    /// Bytes of heap this delay holds.
    pub fn heap_bytes(&self) -> usize {
        self.line.heap_bytes()
    }

    /// Forget the history.
    pub fn reset(&mut self) {
        self.line.reset();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integer_delay_shifts() {
        let mut d = DelayLine::new(3).unwrap();
        let out: Vec<f64> = (1..=7).map(|k| d.step(k as f64)).collect();
        assert_eq!(out, vec![1.0, 1.0, 1.0, 1.0, 2.0, 3.0, 4.0]);
        let mut z = DelayLine::new(0).unwrap();
        assert_eq!(z.step(5.0), 5.0);
    }

    #[test]
    fn block_equals_step() {
        for frames in [0, 1, 3, 7] {
            let mut a = DelayLine::new(frames).unwrap();
            let mut s = a.clone();
            let x: Vec<f64> = (0..30).map(|k| k as f64 * 1.5 - 3.0).collect();
            let mut out = vec![0.0; 30];
            a.process_block(&x[..2], &mut out[..2]);
            a.process_block(&x[2..20], &mut out[2..20]);
            a.process_block(&x[20..], &mut out[20..]);
            for k in 0..30 {
                assert_eq!(out[k], s.step(x[k]), "frames {frames}, k {k}");
            }
        }
    }

    #[test]
    fn fractional_block_equals_step() {
        for d in [0.0, 0.4, 1.0, 2.75] {
            let mut a = LinearFractionalDelay::new(d).unwrap();
            let mut s = a.clone();
            let x: Vec<f64> = (0..30).map(|k| (k as f64 * 0.9).sin()).collect();
            let mut out = vec![0.0; 30];
            a.process_block(&x[..2], &mut out[..2]);
            a.process_block(&x[2..], &mut out[2..]);
            for k in 0..30 {
                assert_eq!(out[k], s.step(x[k]), "d {d}, k {k}");
            }
        }
    }

    #[test]
    fn fractional_interpolates() {
        let mut d = LinearFractionalDelay::new(1.25).unwrap();
        let out: Vec<f64> = (0..6).map(|k| d.step(k as f64)).collect();
        // A ramp delayed by 1.25 frames, after priming with 0.
        for (k, y) in out.iter().enumerate().skip(3) {
            assert!((y - (k as f64 - 1.25)).abs() < 1e-12);
        }
        assert!(LinearFractionalDelay::new(-0.5).is_err());
        assert!(LinearFractionalDelay::new(f64::INFINITY).is_err());
    }
}
