//! One channel of any filter of the core: a closed enum over the kinds, so the
//! per-sample path is a `match`, not a virtual call, and nothing allocates.

use crate::adaptive::Adaptive;
use crate::change::ChangeDetecting;
use crate::delay::{DelayLine, LinearFractionalDelay};
use crate::iir::Iir;
use crate::pose::{PosePredictor, POSE_OUTPUTS};
use crate::statespace::{StateSpaceCoeff, StateSpaceFull};
use crate::spike::SpikeReducer;
use crate::velocity::VelocityFir;
use crate::scheduled::Scheduled;

/// Names of the input signals of a filter, in the order `step` takes them.
pub type Inputs = &'static [&'static str];

/// Signal delay: one input `x`.
pub const INPUTS_X: Inputs = &["x"];
/// Velocity-based predictors: the state `y` and its rate `dy`.
pub const INPUTS_Y_DY: Inputs = &["y", "dy"];
/// Reference-model state-space predictors: state, rate, acceleration, control.
pub const INPUTS_Y_DY_DDY_U: Inputs = &["y", "dy", "ddy", "u"];

/// A single-channel filter of any kind.
#[derive(Debug, Clone)]
pub enum Stage {
    /// Integer-frame delay line, Eq. (2.5).
    Delay(DelayLine),
    /// Fractional delay by linear interpolation.
    LinearDelay(LinearFractionalDelay),
    /// Discrete Pade delay, Eqs. (2.7)-(2.8), or any other stable IIR.
    PadeDelay(Iir),
    /// Discrete lead/lag, Eqs. (3.8)-(3.9); the predictor acts on `y` only.
    LeadLag(Iir),
    /// Extrapolator, Eq. (3.17), or McFarland, Eq. (3.11).
    Velocity(VelocityFir),
    /// Spike reduction, Eqs. (4.1)-(4.2), after an inner predictor.
    Spike(Box<Stage>, SpikeReducer),
    /// Adaptive velocity-history predictor, Eqs. (4.14)-(4.28) (boxed: it
    /// carries a 16 x 16 covariance).
    Adaptive(Box<Adaptive>),
    /// Five-coefficient state-space predictor, Eqs. (4.42)/(4.43)/(4.57).
    StateSpaceCoeff(StateSpaceCoeff),
    /// Full n-state reference-model predictor, Eq. (4.41).
    StateSpace(Box<StateSpaceFull>),
    /// Pose (quaternion + position) predictor, seven outputs ([`crate::pose`]).
    Pose(Box<PosePredictor>),
    /// Adaptive predictor with a CUSUM change detector ([`crate::change`]).
    Change(Box<ChangeDetecting>),
    /// Gain-scheduled five-coefficient predictor, Eq. (D.6) tabulated ([`crate::scheduled`]).
    Scheduled(Box<Scheduled>),
}

impl Stage {
    /// Run one sample; `x` holds the inputs named by [`Stage::inputs`].
    #[inline]
    pub fn step(&mut self, x: &[f64]) -> f64 {
        match self {
            Stage::Delay(d) => d.step(x[0]),
            Stage::LinearDelay(d) => d.step(x[0]),
            Stage::PadeDelay(f) => f.step(x[0]),
            Stage::LeadLag(f) => f.step(x[0]),
            Stage::Velocity(f) => f.step(x[0], x[1]),
            Stage::Spike(inner, s) => {
                let yp = inner.step(x);
                s.step(x[0], yp)
            }
            Stage::Adaptive(f) => f.step(x[0], x[1]),
            Stage::StateSpaceCoeff(f) => f.step(x[0], x[1], x[2], x[3]),
            Stage::StateSpace(f) => f.step(x[0], x[1], x[2], x[3]),
            Stage::Change(f) => f.step(x[0], x[1]),
            Stage::Scheduled(f) => f.step(x[0], x[1], x[2], x[3], x[4]),
            Stage::Pose(f) => {
                let mut o = [0.0; POSE_OUTPUTS];
                f.step(x, &mut o);
                o[0]
            }
        }
    }

    /// Outputs per sample: 1, or [`POSE_OUTPUTS`] for pose kinds.
    pub fn n_outputs(&self) -> usize {
        match self {
            Stage::Pose(_) => POSE_OUTPUTS,
            _ => 1,
        }
    }

    /// Run one sample writing all [`Stage::n_outputs`] outputs into `out`.
    #[inline]
    pub fn step_into(&mut self, x: &[f64], out: &mut [f64]) {
        match self {
            Stage::Pose(f) => f.step(x, out),
            _ => out[0] = self.step(x),
        }
    }

    /// Many samples of finite input at once (`x[i]` is input `i`, all of
    /// `out.len()` samples): block forms where a kind has one, else `step` in
    /// a loop. Equal to calling [`Stage::step`] sample by sample.
    pub fn process_block(&mut self, x: &[&[f64]], out: &mut [f64]) {
        match self {
            Stage::Delay(d) => d.process_block(x[0], out),
            Stage::LinearDelay(d) => d.process_block(x[0], out),
            Stage::PadeDelay(f) | Stage::LeadLag(f) => f.process_block(x[0], out),
            Stage::Velocity(f) => f.process_block(x[0], x[1], out),
            Stage::StateSpaceCoeff(f) => f.process_block(x[0], x[1], x[2], x[3], out),
            Stage::Spike(inner, s) => {
                inner.process_block(x, out);
                for (o, &y) in out.iter_mut().zip(x[0]) {
                    *o = s.step(y, *o);
                }
            }
            Stage::Pose(f) => {
                let ni = x.len();
                let mut buf = [0.0; crate::filter::MAX_INPUTS];
                for (k, o) in out.chunks_exact_mut(POSE_OUTPUTS).enumerate() {
                    for i in 0..ni {
                        buf[i] = x[i][k];
                    }
                    f.step(&buf[..ni], o);
                }
            }
            _ => {
                let ni = x.len();
                let mut buf = [0.0; crate::filter::MAX_INPUTS];
                for (k, o) in out.iter_mut().enumerate() {
                    for i in 0..ni {
                        buf[i] = x[i][k];
                    }
                    *o = self.step(&buf[..ni]);
                }
            }
        }
    }

    /// [`Stage::process_block`] with the input guard fused into the kernel,
    /// for the kinds that have such a form (the velocity forms): true when it
    /// ran and every input was within `max_abs`; false, with the state
    /// unchanged and `out` scratch, when it did not prove that or the kind
    /// has no fused form (the caller then guards the block itself).
    pub fn process_block_within(&mut self, x: &[&[f64]], out: &mut [f64], max_abs: f64) -> bool {
        match self {
            Stage::Velocity(f) => f.process_block_within(x[0], x[1], out, max_abs),
            Stage::StateSpaceCoeff(f) => f.process_block_within(x[0], x[1], x[2], x[3], out, max_abs),
            _ => false,
        }
    }

    /// [`crate::filter::Filter::process`] gives the kind blocks of 1024
    /// frames: the state-space coefficient form reads its block once (its
    /// guard is fused) and steps a few frames per block up to its
    /// integral's chunk boundaries, so longer blocks cost less.
    pub fn long_blocks(&self) -> bool {
        matches!(self, Stage::StateSpaceCoeff(_))
    }

    /// Input signal names.
    pub fn inputs(&self) -> Inputs {
        match self {
            Stage::Delay(_) | Stage::LinearDelay(_) | Stage::PadeDelay(_) => INPUTS_X,
            Stage::LeadLag(_) => &["y"],
            Stage::Velocity(_) | Stage::Adaptive(_) | Stage::Change(_) => INPUTS_Y_DY,
            Stage::StateSpaceCoeff(_) | Stage::StateSpace(_) => INPUTS_Y_DY_DDY_U,
            Stage::Spike(inner, _) => inner.inputs(),
            Stage::Pose(f) => f.inputs(),
            Stage::Scheduled(_) => crate::scheduled::INPUTS,
        }
    }

    /// The next `step` runs on inputs replaced by the input guard of
    /// [`crate::filter`] (non-finite or beyond `max_abs`): kinds with long
    /// memories protect it (adaptive: no learning from a window holding this
    /// frame; state-space: the integral restarts at the next clean frame;
    /// spike reduction: its tracking restarts). The others just hold.
    pub fn disturb(&mut self) {
        match self {
            Stage::Spike(inner, s) => {
                inner.disturb();
                s.disturb();
            }
            Stage::Adaptive(f) => f.disturb(),
            Stage::StateSpaceCoeff(f) => f.disturb(),
            Stage::StateSpace(f) => f.disturb(),
            Stage::Change(f) => f.disturb(),
            Stage::Scheduled(f) => f.disturb(),
            _ => {}
        }
    }

    /// Frames after which this stage's output no longer depends on an input
    /// sample (its finite history; for an IIR filter its order, the rest
    /// fades geometrically). Spike reduction passes the prediction unlimited
    /// this long after a disturbance.
    pub fn settle_frames(&self) -> usize {
        match self {
            Stage::Delay(d) => d.frames(),
            Stage::LinearDelay(_) | Stage::PadeDelay(_) | Stage::LeadLag(_) => 2,
            Stage::Velocity(f) => f.coefficients().len() - 1,
            Stage::Spike(inner, _) => inner.settle_frames() + 1,
            Stage::Adaptive(f) => f.config().taps - 1,
            // Memoryless but for the integral, which restarts after a disturbance;
            // kinds added later default to 0 until they say otherwise.
            #[allow(unreachable_patterns)]
            _ => 0,
        }
    }

    /// Forget all history.
    pub fn reset(&mut self) {
        match self {
            Stage::Delay(d) => d.reset(),
            Stage::LinearDelay(d) => d.reset(),
            Stage::PadeDelay(f) | Stage::LeadLag(f) => f.reset(),
            Stage::Velocity(f) => f.reset(),
            Stage::Spike(inner, s) => {
                inner.reset();
                s.reset();
            }
            Stage::Adaptive(f) => f.reset(),
            Stage::StateSpaceCoeff(f) => f.reset(),
            Stage::StateSpace(f) => f.reset(),
            Stage::Pose(f) => f.reset(),
            Stage::Change(f) => f.reset(),
            Stage::Scheduled(f) => f.reset(),
        }
    }

    /// The filter's current coefficients: theta of an adaptive predictor
    /// (changes every frame), b of a McFarland/extrapolator, c0..c4 of the
    /// coefficient form; empty for kinds without such coefficients. Spike
    /// reduction reports its inner predictor's.
    pub fn coefficients(&self) -> &[f64] {
        match self {
            Stage::Adaptive(f) => f.theta(),
            Stage::Change(f) => f.inner().theta(),
            Stage::Velocity(f) => f.coefficients(),
            Stage::StateSpaceCoeff(f) => f.coefficients(),
            Stage::Spike(inner, _) => inner.coefficients(),
            Stage::Scheduled(f) => f.coefficients(),
            _ => &[],
        }
    }

    /// Length of [`Stage::covariance`]: m*m (RLS), 1 (SA), else 0.
    pub fn covariance_len(&self) -> usize {
        match self {
            Stage::Adaptive(f) => f.covariance_len(),
            Stage::Change(f) => f.inner().covariance_len(),
            Stage::Spike(inner, _) => inner.covariance_len(),
            _ => 0,
        }
    }

    /// Write the adaptive predictor's covariance P into `out` (see
    /// [`Adaptive::covariance`]); returns the length written.
    pub fn covariance(&self, out: &mut [f64]) -> usize {
        match self {
            Stage::Adaptive(f) => f.covariance(out),
            Stage::Change(f) => f.inner().covariance(out),
            Stage::Spike(inner, _) => inner.covariance(out),
            _ => 0,
        }
    }

    /// Bytes of heap one channel of this stage holds (boxes and rings), for
    /// the memory check of [`crate::filter::Filter`].
    pub fn heap_bytes(&self) -> usize {
        match self {
            Stage::Delay(d) => d.heap_bytes(),
            Stage::LinearDelay(d) => d.heap_bytes(),
            Stage::Spike(inner, s) => std::mem::size_of::<Stage>() + inner.heap_bytes() + s.heap_bytes(),
            Stage::Adaptive(f) => f.heap_bytes(),
            Stage::StateSpace(_) => std::mem::size_of::<StateSpaceFull>(),
            Stage::Pose(f) => std::mem::size_of::<PosePredictor>() + f.heap_bytes(),
            Stage::Change(f) => f.heap_bytes(),
            Stage::Scheduled(_) => std::mem::size_of::<Scheduled>(),
            Stage::PadeDelay(_) | Stage::LeadLag(_) | Stage::Velocity(_) | Stage::StateSpaceCoeff(_) => 0,
        }
    }

    /// Frames at which spike reduction acted (0 for other kinds).
    pub fn spikes(&self) -> u64 {
        match self {
            Stage::Spike(_, s) => s.spikes(),
            _ => 0,
        }
    }

    /// The change detector's state `[statistic, threshold, reference
    /// variance, alarms, armed (0/1)]`, or None for kinds without one.
    pub fn detector_state(&self) -> Option<[f64; 5]> {
        match self {
            Stage::Change(f) => Some([
                f.statistic(),
                f.config().threshold,
                f.reference_variance(),
                f.alarms() as f64,
                if f.armed() { 1.0 } else { 0.0 },
            ]),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::spec::{build, parse};

    #[test]
    fn coefficients_and_covariance_dispatch() {
        let mut s = build(&parse(r#"{"kind":"spike_reduction","inner":{"kind":"adaptive","algorithm":"sa","delay_frames":2}}"#).unwrap()).unwrap();
        assert_eq!(s.inputs(), &["y", "dy"]);
        for k in 0..30 {
            let t = k as f64 * 0.1;
            s.step(&[t.sin(), t.cos()]);
        }
        assert_eq!(s.coefficients().len(), 3);
        assert!(s.coefficients().iter().any(|c| *c != 0.0));
        assert_eq!(s.covariance_len(), 1);
        let mut p = [0.0];
        assert_eq!(s.covariance(&mut p), 1);
        assert!(p[0] > 0.0);
        let m = build(&parse(r#"{"kind":"mcfarland","b":[0.1,0.2]}"#).unwrap()).unwrap();
        assert_eq!(m.coefficients(), &[0.1, 0.2]);
        assert_eq!(m.covariance_len(), 0);
        let c = build(&parse(r#"{"kind":"state_space_coeff","c":[1,2,3,4,5],"frame_s":0.1}"#).unwrap()).unwrap();
        assert_eq!(c.inputs(), &["y", "dy", "ddy", "u"]);
        assert_eq!(c.coefficients(), &[1.0, 2.0, 3.0, 4.0, 5.0]);
        let d = build(&parse(r#"{"kind":"delay_line","frames":1}"#).unwrap()).unwrap();
        assert!(d.coefficients().is_empty());
    }
}
