//! One channel of any filter of the core: a closed enum over the kinds, so the
//! per-sample path is a `match`, not a virtual call, and nothing allocates.

use crate::delay::{DelayLine, LinearFractionalDelay};
use crate::iir::Iir;
use crate::spike::SpikeReducer;
use crate::velocity::VelocityFir;

/// Names of the input signals of a filter, in the order `step` takes them.
pub type Inputs = &'static [&'static str];

/// Signal delay: one input `x`.
pub const INPUTS_X: Inputs = &["x"];
/// Velocity-based predictors: the state `y` and its rate `dy`.
pub const INPUTS_Y_DY: Inputs = &["y", "dy"];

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
        }
    }

    /// Input signal names.
    pub fn inputs(&self) -> Inputs {
        match self {
            Stage::Delay(_) | Stage::LinearDelay(_) | Stage::PadeDelay(_) => INPUTS_X,
            Stage::LeadLag(_) => &["y"],
            Stage::Velocity(_) => INPUTS_Y_DY,
            Stage::Spike(inner, _) => inner.inputs(),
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
        }
    }

    /// Frames at which spike reduction acted (0 for other kinds).
    pub fn spikes(&self) -> u64 {
        match self {
            Stage::Spike(_, s) => s.spikes(),
            _ => 0,
        }
    }
}
