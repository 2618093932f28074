//! The piloted closed loop's per-frame arithmetic, one call per frame: the
//! aircraft's observation (Eqs. (F.1), (F.4)), the visual path (compensator,
//! delay line of Eq. (2.5), the asynchronous interpolation of Eq. (2.13)), the
//! task pilot and the other axis's regulator (`sim/pilot.py`'s
//! `LinearPilot`), the surface commands and the run's logs.
//!
//! This is the Python loop of `delaycomp.sim.loop.fly` (roll or pitch tracking
//! on a JSBSim aircraft) moved into the core, operation for operation, so that
//! a run gives the same numbers to the bit: the same expressions in the same
//! order (no fused multiply-add, the C library's `sin`, `cos`, `tan` as
//! Python's `math` calls them). Only the JSBSim property reads, the two
//! control writes and `fdm.run()` stay with the caller (the PyO3 class
//! `delaycomp._core.PilotedLoop` calls them per frame).
//!
//! # Memory
//! Every buffer (the delay lines, the remnant, the commands, the logs of all
//! `frames` frames) is allocated by [`PilotedLoop::new`]; [`PilotedLoop::step`]
//! never allocates (`tests/no_alloc.rs`).
//!
//! # Non-finite samples
//! The compensator is a [`Filter`] and holds a non-finite input as documented
//! there. The rest is the arithmetic of the Python loop, which passes a NaN or
//! an infinity of a property read on as it is (into the logs and, through the
//! pilot, the controls): a diverged JSBSim state shows in the record rather
//! than being hidden. A non-finite control command is written to JSBSim as
//! the Python loop wrote it (the clip of `[-1, 1]` leaves NaN as NaN).

use crate::error::{Error, Result};
use crate::filter::Filter;

/// Property values read per frame, in this order: `attitude/phi-rad`,
/// `attitude/theta-rad`, `velocities/[pqr]-rad_sec`,
/// `accelerations/[pqr]dot-rad_sec2`.
pub const RAW_PER_FRAME: usize = 8;

/// Largest pilot (or regulator) order: the degree of H(s)'s denominator.
pub const MAX_PILOT_ORDER: usize = 16;

/// Largest pilot delay, in frames.
pub const MAX_PILOT_DELAY_FRAMES: usize = 1 << 16;

/// Largest visual delay, in frames (as [`crate::delay::MAX_DELAY_FRAMES`]).
pub const MAX_VISUAL_DELAY_FRAMES: usize = crate::delay::MAX_DELAY_FRAMES;

/// Largest run, in frames (about 97 hours at 60 Hz): the logs of a longer run
/// (13 floats per frame) would pass 2 GiB.
pub const MAX_FRAMES: usize = 1 << 24;

/// The aircraft's observation at a frame boundary: the task axis's angle y,
/// its rate y' (Eq. (F.1) moved back half a JSBSim step, the Eq. (F.8) part of
/// y'' times `dt/2`) and acceleration y'' (Eq. (F.4) with its Q term), and the
/// other axis's angle. The expressions of `JSBSimAircraft.frame_functions`.
#[derive(Debug, Clone, Copy)]
pub struct Observer {
    roll: bool,
    rate: bool,
    accel: bool,
    half_dt: f64,
}

/// One frame's observation: `(y, y', y_other, y'')`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// The task axis's angle (rad).
    pub y: f64,
    /// Its rate (rad/s); 0 when not computed.
    pub dy: f64,
    /// The other axis's angle (rad).
    pub y_other: f64,
    /// The task axis's acceleration (rad/s^2); 0 when not computed.
    pub ddy: f64,
}

impl Observer {
    /// The roll (`roll = true`: y = phi) or pitch (y = theta) axis; `rate` and
    /// `accel` say whether y' and y'' are computed (else 0.0; `accel` implies
    /// `rate`); `half_dt_s` is half of JSBSim's step.
    pub fn new(roll: bool, rate: bool, accel: bool, half_dt_s: f64) -> Result<Self> {
        if !half_dt_s.is_finite() || half_dt_s < 0.0 {
            return Err(Error::param("half_dt_s", format!("must be finite and >= 0, got {half_dt_s}")));
        }
        Ok(Observer { roll, rate: rate || accel, accel, half_dt: half_dt_s })
    }

    /// The observation from the property values `raw` (see [`RAW_PER_FRAME`]).
    #[inline]
    pub fn observe(&self, raw: &[f64; RAW_PER_FRAME]) -> Observation {
        let [phi, theta, p, q, r, pd, qd, rd] = *raw;
        let h = self.half_dt;
        if !self.rate {
            let (y, yo) = if self.roll { (phi, theta) } else { (theta, phi) };
            return Observation { y, dy: 0.0, y_other: yo, ddy: 0.0 };
        }
        let sp = phi.sin();
        let cp = phi.cos();
        if self.roll {
            let tt = theta.tan();
            let a = q * sp + r * cp;
            let ad = qd * sp + rd * cp;
            let dphi = p + a * tt - h * (pd + ad * tt);
            let ddy = if self.accel {
                // Eq. (F.4) with tan as sin/cos (topodetic.euler_accelerations_step).
                let ct = theta.cos();
                let t2 = theta.sin() / ct;
                let b = q * cp - r * sp;
                pd + ad * t2 + (t2 * b * (p + a * t2) + a / (ct * ct) * b)
            } else {
                0.0
            };
            Observation { y: phi, dy: dphi, y_other: theta, ddy }
        } else {
            let dth = q * cp - r * sp - h * (qd * cp - rd * sp);
            let ddy = if self.accel {
                let a = q * sp + r * cp;
                qd * cp - rd * sp - a * (p + a * (theta.sin() / theta.cos()))
            } else {
                0.0
            };
            Observation { y: theta, dy: dth, y_other: phi, ddy }
        }
    }
}

/// A linear pilot `u = H(z) e + n` (`sim/pilot.py`'s `LinearPilot`): the
/// ZOH-discretized H in direct form II transposed, the pilot's delay of
/// `delay_frames` whole frames plus a linearly interpolated fraction, and the
/// remnant: a given unit-variance noise sequence scaled by
/// `sqrt(remnant_ratio * ms)`, ms the running mean square of the noise-free
/// output (exponential, factor `alpha`).
#[derive(Debug, Clone)]
pub struct PilotStage {
    b: Vec<f64>,
    a: Vec<f64>,
    z: Vec<f64>,
    error_scale: f64,
    line: Vec<f64>,
    head: usize,
    delay_frames: usize,
    frac: f64,
    remnant_ratio: f64,
    alpha: f64,
    ms: f64,
    noise: Vec<f64>,
    ni: usize,
}

impl PilotStage {
    /// `b` (n + 1 values) and `a` (n values: the monic denominator without its
    /// leading 1) of `y(k) = b0 x(k) + ... - a1 y(k-1) - ...`; `x = error_scale
    /// * e`. `noise` is the remnant's unit-variance sequence, one value per
    /// frame (needed when `remnant_ratio` is not 0).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        b: &[f64],
        a: &[f64],
        error_scale: f64,
        delay_frames: usize,
        frac: f64,
        remnant_ratio: f64,
        alpha: f64,
        noise: &[f64],
    ) -> Result<Self> {
        if a.len() > MAX_PILOT_ORDER {
            return Err(Error::param("a", format!("order {} exceeds the maximum {MAX_PILOT_ORDER}", a.len())));
        }
        if b.len() != a.len() + 1 {
            return Err(Error::param("b", format!("needs {} values (len(a) + 1), got {}", a.len() + 1, b.len())));
        }
        if let Some(x) = b.iter().chain(a).chain([error_scale, alpha].iter()).find(|x| !x.is_finite()) {
            return Err(Error::param("b, a, error_scale, alpha", format!("must be finite, got {x}")));
        }
        if delay_frames > MAX_PILOT_DELAY_FRAMES {
            return Err(Error::param(
                "delay_frames",
                format!("{delay_frames} exceeds the maximum {MAX_PILOT_DELAY_FRAMES}"),
            ));
        }
        if !(0.0..1.0).contains(&frac) {
            return Err(Error::param("frac", format!("must lie in [0, 1), got {frac}")));
        }
        if !remnant_ratio.is_finite() || remnant_ratio < 0.0 {
            return Err(Error::param("remnant_ratio", format!("must be finite and >= 0, got {remnant_ratio}")));
        }
        Ok(PilotStage {
            b: b.to_vec(),
            a: a.to_vec(),
            z: vec![0.0; a.len().max(1)],
            error_scale,
            line: vec![0.0; delay_frames + 2],
            head: 0,
            delay_frames,
            frac,
            remnant_ratio,
            alpha,
            ms: 0.0,
            noise: noise.to_vec(),
            ni: 0,
        })
    }

    /// Frames of remnant the pilot holds.
    pub fn noise_len(&self) -> usize {
        self.noise.len()
    }

    /// Whether the pilot has a remnant.
    pub fn has_remnant(&self) -> bool {
        self.remnant_ratio != 0.0
    }

    /// One frame: the perceived error `e` in, the control out. The caller
    /// makes sure the noise lasts (see [`PilotedLoop::new`]); past its end the
    /// remnant is 0.
    #[inline]
    pub fn step(&mut self, e: f64) -> f64 {
        let x = e * self.error_scale;
        let n = self.a.len();
        let y = if n == 0 {
            self.b[0] * x
        } else {
            let y = self.b[0] * x + self.z[0];
            for i in 0..n - 1 {
                self.z[i] = self.z[i + 1] + self.b[i + 1] * x - self.a[i] * y;
            }
            self.z[n - 1] = self.b[n] * x - self.a[n - 1] * y;
            y
        };
        // The delay line holds the last delay_frames + 2 outputs of H (zeros before).
        let len = self.line.len();
        self.line[self.head] = y;
        let back = |j: usize| (self.head + len - j) % len;
        let mut u = self.line[back(self.delay_frames)];
        if self.frac != 0.0 {
            u = (1.0 - self.frac) * u + self.frac * self.line[back(self.delay_frames + 1)];
        }
        self.head = if self.head + 1 == len { 0 } else { self.head + 1 };
        if self.remnant_ratio != 0.0 {
            self.ms += self.alpha * (u * u - self.ms);
            let w = self.noise.get(self.ni).copied().unwrap_or(0.0);
            u += (self.remnant_ratio * self.ms).sqrt() * w;
            self.ni += 1;
        }
        u
    }

    /// Zero the state and rewind the remnant.
    pub fn reset(&mut self) {
        self.z.fill(0.0);
        self.line.fill(0.0);
        self.head = 0;
        self.ms = 0.0;
        self.ni = 0;
    }
}

/// The visual path: the compensator's output delayed by `delay_frames` whole
/// frames (Eq. (2.5), the first output repeated until then), and, with an
/// asynchronous pattern, a further fraction `f = t_d(m)/T` of a frame by linear
/// interpolation between frames (Eq. (2.13); `VisualPath` of `sim/loop.py`).
#[derive(Debug, Clone)]
pub struct VisualDelay {
    buf: Vec<f64>,
    delay_frames: usize,
    fracs: Vec<f64>,
    first: f64,
    k: usize,
}

impl VisualDelay {
    /// `fracs` is one period of the asynchronous delay in frames, each in
    /// [0, 1] (empty: synchronous transfer).
    pub fn new(delay_frames: usize, fracs: &[f64]) -> Result<Self> {
        if delay_frames > MAX_VISUAL_DELAY_FRAMES {
            return Err(Error::param(
                "delay_frames",
                format!("{delay_frames} exceeds the maximum {MAX_VISUAL_DELAY_FRAMES}"),
            ));
        }
        // 1 + 1e-12/T of the Python check, rounded up: a fraction is at most one frame.
        if let Some(f) = fracs.iter().find(|f| !(0.0..=1.0 + 1e-9).contains(*f)) {
            return Err(Error::param("async_fracs", format!("each must lie in [0, 1], got {f}")));
        }
        Ok(VisualDelay { buf: vec![0.0; delay_frames + 2], delay_frames, fracs: fracs.to_vec(), first: 0.0, k: 0 })
    }

    /// One frame: the compensator's output in, the displayed value out.
    #[inline]
    pub fn step(&mut self, yp: f64) -> f64 {
        let len = self.buf.len();
        let k = self.k;
        self.buf[k % len] = yp;
        if k == 0 {
            self.first = yp;
        }
        let nd = self.delay_frames;
        let mut v = if k >= nd { self.buf[(k - nd) % len] } else { self.first };
        if !self.fracs.is_empty() {
            let f = self.fracs[k % self.fracs.len()];
            if f != 0.0 {
                let v1 = if k > nd { self.buf[(k - nd - 1) % len] } else { self.first };
                v = (1.0 - f) * v + f * v1;
            }
        }
        self.k += 1;
        v
    }

    /// Forget the history.
    pub fn reset(&mut self) {
        self.buf.fill(0.0);
        self.first = 0.0;
        self.k = 0;
    }
}

/// Indices into `(y, y', y'', u)` of a compensator's inputs, at most 4.
#[derive(Debug, Clone, Copy)]
struct InputMap {
    idx: [usize; 4],
    len: usize,
}

/// The logs of a run, one value per frame (the raw reads 8 per frame).
#[derive(Debug, Clone)]
pub struct Logs {
    /// The property values read, [`RAW_PER_FRAME`] per frame.
    pub raw: Vec<f64>,
    /// What the pilot saw (the visual path's output).
    pub y_visual: Vec<f64>,
    /// The task pilot's output.
    pub u: Vec<f64>,
    /// The task axis's applied command relative to trim (after the clip).
    pub u_applied: Vec<f64>,
    /// The regulator's output (0 without a regulator).
    pub u_other: Vec<f64>,
}

/// The whole per-frame path of a tracking run (see the module documentation).
#[derive(Debug, Clone)]
pub struct PilotedLoop {
    observer: Observer,
    inputs: Option<InputMap>,
    visual: VisualDelay,
    pilot: PilotStage,
    regulator: Option<PilotStage>,
    commands: Vec<f64>,
    y0_other: f64,
    trim_aileron: f64,
    trim_elevator: f64,
    u_prev: f64,
    k: usize,
    logs: Logs,
}

impl PilotedLoop {
    /// A run of `commands.len()` frames. `inputs` names the compensator's
    /// inputs by their index in `(y, y', y'', u)` (None: no compensator);
    /// `y0_other` is the regulated axis's trim angle; the trims are the surface
    /// commands the pilots' outputs are added to (roll: aileron += u, elevator
    /// -= regulator; pitch: elevator -= u, aileron += regulator).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        observer: Observer,
        inputs: Option<&[usize]>,
        visual: VisualDelay,
        pilot: PilotStage,
        regulator: Option<PilotStage>,
        commands: &[f64],
        y0_other: f64,
        trim_aileron: f64,
        trim_elevator: f64,
    ) -> Result<Self> {
        let n = commands.len();
        if n > MAX_FRAMES {
            return Err(Error::param("commands", format!("{n} frames exceed the maximum {MAX_FRAMES}")));
        }
        let inputs = match inputs {
            None => None,
            Some(ix) => {
                if ix.is_empty() || ix.len() > 4 || ix.iter().any(|&i| i > 3) {
                    return Err(Error::param("inputs", format!("must be 1 to 4 indices into (y, dy, ddy, u), got {ix:?}")));
                }
                let mut idx = [0; 4];
                idx[..ix.len()].copy_from_slice(ix);
                Some(InputMap { idx, len: ix.len() })
            }
        };
        for (name, p) in [("pilot", Some(&pilot)), ("regulator", regulator.as_ref())] {
            if let Some(p) = p {
                if p.has_remnant() && p.noise_len() < n {
                    return Err(Error::param(
                        name,
                        format!("the remnant holds {} frames of noise, the run needs {n}", p.noise_len()),
                    ));
                }
            }
        }
        Ok(PilotedLoop {
            observer,
            inputs,
            visual,
            pilot,
            regulator,
            commands: commands.to_vec(),
            y0_other,
            trim_aileron,
            trim_elevator,
            u_prev: 0.0,
            k: 0,
            logs: Logs {
                raw: vec![0.0; RAW_PER_FRAME * n],
                y_visual: vec![0.0; n],
                u: vec![0.0; n],
                u_applied: vec![0.0; n],
                u_other: vec![0.0; n],
            },
        })
    }

    /// Frames in the run.
    pub fn frames(&self) -> usize {
        self.commands.len()
    }

    /// Frames done.
    pub fn frames_done(&self) -> usize {
        self.k
    }

    /// Number of compensator inputs (0: none); the filter passed to
    /// [`step`](Self::step) must take that many.
    pub fn n_inputs(&self) -> usize {
        self.inputs.map_or(0, |m| m.len)
    }

    /// One frame from the property values `raw` read at its start: returns the
    /// surface commands `(aileron, elevator)` to write before JSBSim runs on
    /// to the next frame. `filter` is the compensator (a single-channel,
    /// single-output filter taking [`n_inputs`](Self::n_inputs) inputs), None
    /// when there is none.
    ///
    /// # Errors
    /// [`Error::Shape`] after the last frame, or when the filter does not fit.
    pub fn step(&mut self, raw: &[f64; RAW_PER_FRAME], filter: Option<&mut Filter>) -> Result<(f64, f64)> {
        let k = self.k;
        if k >= self.commands.len() {
            return Err(Error::Shape(format!("the run has {} frames, all done", self.commands.len())));
        }
        let o = self.observer.observe(raw);
        let yp = match (self.inputs, filter) {
            (None, None) => o.y,
            (Some(m), Some(f)) => {
                let all = [o.y, o.dy, o.ddy, self.u_prev];
                let mut x = [0.0; 4];
                for (xi, &i) in x.iter_mut().zip(&m.idx[..m.len]) {
                    *xi = all[i];
                }
                let mut out = [0.0];
                f.step(&x[..m.len], &mut out)?;
                out[0]
            }
            (None, Some(_)) => return Err(Error::Shape("a filter was given to a loop without a compensator".into())),
            (Some(_), None) => return Err(Error::Shape("the loop's compensator filter is missing".into())),
        };
        let yv = self.visual.step(yp);
        let u = self.pilot.step(self.commands[k] - yv);
        let ur = match self.regulator.as_mut() {
            Some(r) => r.step(self.y0_other - o.y_other),
            None => 0.0,
        };
        let (ta, te) = (self.trim_aileron, self.trim_elevator);
        let (ail, elev, applied) = if self.observer.roll {
            let a = clip(ta + u);
            let e = clip(te - ur);
            (a, e, a - ta)
        } else {
            let a = clip(ta + ur);
            let e = clip(te - u);
            (a, e, te - e)
        };
        self.u_prev = applied;
        self.logs.raw[RAW_PER_FRAME * k..RAW_PER_FRAME * (k + 1)].copy_from_slice(raw);
        self.logs.y_visual[k] = yv;
        self.logs.u[k] = u;
        self.logs.u_applied[k] = applied;
        self.logs.u_other[k] = ur;
        self.k = k + 1;
        Ok((ail, elev))
    }

    /// The logs (of all frames; those not done yet are 0).
    pub fn logs(&self) -> &Logs {
        &self.logs
    }
}

/// The surface command's saturation at +-1, as the Python loop writes it (NaN
/// stays NaN).
#[inline]
#[allow(clippy::manual_clamp)] // the Python loop's comparisons, written out
fn clip(x: f64) -> f64 {
    if x < -1.0 {
        -1.0
    } else if x > 1.0 {
        1.0
    } else {
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A direct transcription of `LinearPilot`'s step (a deque as a Vec).
    #[allow(clippy::too_many_arguments)]
    fn pilot_reference(b: &[f64], a: &[f64], es: f64, nd: usize, frac: f64, rr: f64, alpha: f64, noise: &[f64], e: &[f64]) -> Vec<f64> {
        let n = a.len();
        let mut z = vec![0.0; n.max(1)];
        let mut hist = vec![0.0; nd + 2];
        let mut ms = 0.0;
        e.iter()
            .enumerate()
            .map(|(k, &ek)| {
                let x = ek * es;
                let mut y = b[0] * x;
                if n > 0 {
                    y += z[0];
                    for i in 0..n - 1 {
                        z[i] = z[i + 1] + b[i + 1] * x - a[i] * y;
                    }
                    z[n - 1] = b[n] * x - a[n - 1] * y;
                }
                hist.remove(0);
                hist.push(y);
                let l = hist.len();
                let mut u = hist[l - 1 - nd];
                if frac != 0.0 {
                    u = (1.0 - frac) * u + frac * hist[l - 2 - nd];
                }
                if rr != 0.0 {
                    ms += alpha * (u * u - ms);
                    u += (rr * ms).sqrt() * noise[k];
                }
                u
            })
            .collect()
    }

    fn signal(n: usize) -> Vec<f64> {
        (0..n).map(|k| (0.37 * k as f64).sin() + 0.2 * (1.3 * k as f64).cos()).collect()
    }

    #[test]
    #[allow(clippy::type_complexity)]
    fn pilot_equals_its_transcription() {
        let e = signal(300);
        let noise: Vec<f64> = signal(300).iter().map(|x| 0.7 * x - 0.1).collect();
        let cases: [(&[f64], &[f64], f64, usize, f64, f64); 4] = [
            (&[0.0, 0.02, 0.019], &[-1.8, 0.81], 1.0, 12, 0.0, 0.1),
            (&[0.5, -0.45], &[-0.9], 57.3, 3, 0.25, 0.0),
            (&[2.0], &[], 1.0, 0, 0.5, 0.3),
            (&[0.1, 0.0, -0.05, 0.02], &[-1.5, 0.7, -0.1], 2.0, 18, 0.0, 0.0),
        ];
        for (b, a, es, nd, frac, rr) in cases {
            let mut p = PilotStage::new(b, a, es, nd, frac, rr, 0.003, &noise).unwrap();
            let got: Vec<f64> = e.iter().map(|&x| p.step(x)).collect();
            let want = pilot_reference(b, a, es, nd, frac, rr, 0.003, &noise, &e);
            assert_eq!(got, want, "b {b:?}");
            p.reset();
            let again: Vec<f64> = e.iter().map(|&x| p.step(x)).collect();
            assert_eq!(again, want);
        }
    }

    #[test]
    fn pilot_first_order_closed_form() {
        // y(k) = 0.5 x(k) + 0.5 y(k-1) for a unit step: 1 - 0.5^(k+1); delayed 2 frames.
        let mut p = PilotStage::new(&[0.5, 0.0], &[-0.5], 1.0, 2, 0.0, 0.0, 0.0, &[]).unwrap();
        let out: Vec<f64> = (0..8).map(|_| p.step(1.0)).collect();
        assert_eq!(&out[..2], &[0.0, 0.0]);
        for (k, &u) in out.iter().enumerate().skip(2) {
            assert_eq!(u, 1.0 - 0.5f64.powi((k - 1) as i32), "frame {k}");
        }
    }

    #[test]
    fn visual_delay_primes_and_interpolates() {
        let mut v = VisualDelay::new(2, &[]).unwrap();
        let out: Vec<f64> = [5.0, 6.0, 7.0, 8.0, 9.0].iter().map(|&x| v.step(x)).collect();
        assert_eq!(out, [5.0, 5.0, 5.0, 6.0, 7.0]);
        let mut v = VisualDelay::new(1, &[0.0, 0.25]).unwrap();
        let out: Vec<f64> = [4.0, 8.0, 12.0, 16.0].iter().map(|&x| v.step(x)).collect();
        // k=1: v=x0=4, v1=first=4 -> 4; k=2: v=8; k=3: 0.75*12 + 0.25*8 = 11.
        assert_eq!(out, [4.0, 4.0, 8.0, 11.0]);
        v.reset();
        assert_eq!(v.step(1.0), 1.0);
        assert!(VisualDelay::new(1, &[1.5]).is_err());
        assert!(VisualDelay::new(MAX_VISUAL_DELAY_FRAMES + 1, &[]).is_err());
    }

    #[test]
    fn observer_matches_closed_forms() {
        // Level (theta = 0): phi' = p + (q sin phi + r cos phi) * 0 - h (pd + 0) = p - h pd.
        let raw = [0.3, 0.0, 0.1, 0.05, -0.02, 0.4, 0.0, 0.0];
        let o = Observer::new(true, true, false, 0.01).unwrap().observe(&raw);
        assert_eq!((o.y, o.y_other, o.ddy), (0.3, 0.0, 0.0));
        assert!((o.dy - (0.1 - 0.01 * 0.4)).abs() < 1e-15);
        // theta = 0: phi'' = pd + theta' (q sin phi + r cos phi), theta' = q cos phi - r sin phi.
        let o = Observer::new(true, true, true, 0.01).unwrap().observe(&raw);
        let (sp, cp) = (0.3f64.sin(), 0.3f64.cos());
        assert!((o.ddy - (0.4 + (0.05 * sp - 0.02 * cp) * (0.05 * cp + 0.02 * sp))).abs() < 1e-15);
        // Pitch, phi = 0: theta' = q - h qd, theta'' = qd - r p (a = r).
        let raw = [0.0, 0.2, 0.1, 0.05, -0.02, 0.4, 0.3, 0.0];
        let o = Observer::new(false, false, true, 0.01).unwrap().observe(&raw);
        assert_eq!((o.y, o.y_other), (0.2, 0.0));
        assert!((o.dy - (0.05 - 0.01 * 0.3)).abs() < 1e-15);
        assert!((o.ddy - (0.3 - (-0.02) * (0.1 + (-0.02) * 0.2f64.tan()))).abs() < 1e-15);
        let o = Observer::new(false, false, false, 0.01).unwrap().observe(&raw);
        assert_eq!((o.y, o.dy, o.ddy), (0.2, 0.0, 0.0));
        assert!(Observer::new(true, true, true, f64::NAN).is_err());
    }

    fn design() -> Filter {
        Filter::from_json(r#"{"kind": "mcfarland", "b": [1.2, -0.2, 0.01]}"#, 1).unwrap()
    }

    fn make_loop(roll: bool, inputs: Option<&[usize]>, n: usize) -> PilotedLoop {
        let noise = signal(n);
        let pilot = PilotStage::new(&[0.0, 0.02, 0.019], &[-1.8, 0.81], 1.0, 12, 0.0, 0.1, 0.003, &noise).unwrap();
        let reg = PilotStage::new(&[0.5, -0.45], &[-0.9], 1.0, 3, 0.0, 0.0, 0.0, &[]).unwrap();
        let cmd: Vec<f64> = signal(n).iter().map(|x| 0.1 * x).collect();
        PilotedLoop::new(
            Observer::new(roll, true, true, 1.0 / 240.0).unwrap(),
            inputs,
            VisualDelay::new(6, &[]).unwrap(),
            pilot,
            Some(reg),
            &cmd,
            0.05,
            0.01,
            -0.2,
        )
        .unwrap()
    }

    #[test]
    fn loop_frame_composes_its_parts() {
        let n = 50;
        let mut filt = design();
        let ni = filt.inputs().len();
        let inputs: Vec<usize> = (0..ni).collect();
        for roll in [true, false] {
            let mut lp = make_loop(roll, Some(&inputs), n);
            let mut reference = make_loop(roll, Some(&inputs), n);
            filt.reset();
            let mut f2 = filt.clone();
            let obs = Observer::new(roll, true, true, 1.0 / 240.0).unwrap();
            let mut vis = VisualDelay::new(6, &[]).unwrap();
            let mut u_prev = 0.0;
            for k in 0..n {
                let x = k as f64 * 0.01;
                let raw = [0.1 * x.sin(), 0.05 + 0.01 * x, 0.2 * x.cos(), 0.01, -0.02, 0.3, 0.1 * x, 0.0];
                let (a, e) = lp.step(&raw, Some(&mut filt)).unwrap();
                // The same frame by hand.
                let o = obs.observe(&raw);
                let all = [o.y, o.dy, o.ddy, u_prev];
                let mut out = [0.0];
                f2.step(&all[..ni], &mut out).unwrap();
                let yv = vis.step(out[0]);
                let u = reference.pilot.step(reference.commands[k] - yv);
                let ur = reference.regulator.as_mut().unwrap().step(0.05 - o.y_other);
                let (wa, we) = if roll { (clip(0.01 + u), clip(-0.2 - ur)) } else { (clip(0.01 + ur), clip(-0.2 - u)) };
                assert_eq!((a, e), (wa, we), "frame {k}");
                u_prev = if roll { wa - 0.01 } else { -0.2 - we };
                assert_eq!(lp.logs().y_visual[k], yv);
                assert_eq!(lp.logs().u_applied[k], u_prev);
                assert_eq!(&lp.logs().raw[8 * k..8 * k + 8], &raw);
            }
            assert_eq!(lp.frames_done(), n);
            assert!(matches!(lp.step(&[0.0; 8], Some(&mut filt)), Err(Error::Shape(_))));
        }
    }

    #[test]
    fn loop_refuses_what_does_not_fit() {
        let mut lp = make_loop(true, None, 10);
        let mut f = design();
        assert!(lp.step(&[0.0; 8], Some(&mut f)).is_err());
        assert!(lp.step(&[0.0; 8], None).is_ok());
        // A filter of 2 inputs where the loop maps 3: the filter's shape error.
        let mut lp = make_loop(true, Some(&[0, 1, 2]), 10);
        let mut f = Filter::from_json(r#"{"kind": "delay_line", "frames": 1}"#, 1).unwrap();
        assert!(matches!(lp.step(&[0.0; 8], Some(&mut f)), Err(Error::Shape(_))));
        // Too little remnant for the run.
        let pilot = PilotStage::new(&[1.0], &[], 1.0, 0, 0.0, 0.1, 0.1, &[0.0; 5]).unwrap();
        let r = PilotedLoop::new(
            Observer::new(true, false, false, 0.0).unwrap(),
            None,
            VisualDelay::new(0, &[]).unwrap(),
            pilot,
            None,
            &[0.0; 6],
            0.0,
            0.0,
            0.0,
        );
        assert!(matches!(r, Err(Error::InvalidParameter { .. })));
        assert!(PilotStage::new(&[1.0, 2.0], &[], 1.0, 0, 0.0, 0.0, 0.0, &[]).is_err());
        assert!(PilotStage::new(&[1.0], &[], 1.0, 0, 1.0, 0.0, 0.0, &[]).is_err());
        assert!(PilotStage::new(&[f64::NAN], &[], 1.0, 0, 0.0, 0.0, 0.0, &[]).is_err());
    }

    #[test]
    fn nonfinite_reads_pass_through_and_the_filter_holds() {
        let mut f = Filter::from_json(r#"{"kind": "delay_line", "frames": 0}"#, 1).unwrap();
        let ni = f.inputs().len();
        let inputs: Vec<usize> = (0..ni).collect();
        let mut lp = make_loop(true, Some(&inputs), 20);
        for k in 0..20 {
            let phi = if k == 5 { f64::NAN } else { 0.01 };
            let (a, e) = lp.step(&[phi, 0.02, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], Some(&mut f)).unwrap();
            assert!(a.is_finite() && e.is_finite(), "frame {k}: the filter held phi, the pilot saw finite input");
        }
        assert!(lp.logs().raw[8 * 5].is_nan(), "the log keeps the read as it was");
        assert_eq!(f.nonfinite_count(), 1);
    }
}
