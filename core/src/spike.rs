//! Spike reduction, Sec. 4.1, Eqs. (4.1)-(4.2), as a stage after any predictor.
//!
//! With `md(k) = max_{i<=k} |y(i) - y(i-1)|` (the largest frame-to-frame change
//! of the undelayed state so far) and `d_p = y_p(k) - y_out(k-1)`, a spike is
//! declared when `r_d = |d_p| / md >= mu` (4.1), and the output becomes
//! `y_out(k) = y_out(k-1) + d_p / r_d` (4.2), i.e. a step of exactly `md` in
//! the direction of `d_p`.
//!
//! Reading of the report: `y_p(k-1)` in (4.2) is taken as the previous *output*
//! of this stage (after any reduction), so that a stream of spikes is limited
//! frame after frame; the inner predictor keeps running on the raw signals.
//! While `md == 0` (the state has not moved yet) any change of the prediction
//! counts as a spike and the output holds.

/// State of the spike-reduction stage (the inner predictor is held by the caller).
#[derive(Debug, Clone)]
pub struct SpikeReducer {
    mu: f64,
    md: f64,
    y_prev: f64,
    out_prev: f64,
    started: bool,
    spikes: u64,
}

impl SpikeReducer {
    /// `mu > 0` is the threshold of Eq. (4.1); the report uses 2.5 up to 200 ms.
    pub fn new(mu: f64) -> crate::error::Result<Self> {
        if !mu.is_finite() || mu <= 0.0 {
            return Err(crate::error::Error::param("mu", format!("must be finite and > 0, got {mu}")));
        }
        Ok(SpikeReducer { mu, md: 0.0, y_prev: 0.0, out_prev: 0.0, started: false, spikes: 0 })
    }

    /// Limit the raw prediction `yp` given the undelayed state `y`.
    #[inline]
    pub fn step(&mut self, y: f64, yp: f64) -> f64 {
        if !self.started {
            self.started = true;
            self.y_prev = y;
            self.out_prev = yp;
            return yp;
        }
        let dy = (y - self.y_prev).abs();
        if dy > self.md {
            self.md = dy;
        }
        self.y_prev = y;
        let dp = yp - self.out_prev;
        let out = if dp != 0.0 && dp.abs() >= self.mu * self.md {
            self.spikes += 1;
            // d_p / r_d = sign(d_p) * md; written this way it stays finite when md = 0.
            self.out_prev + dp.signum() * self.md
        } else {
            yp
        };
        self.out_prev = out;
        out
    }

    /// Number of frames at which Eq. (4.2) was applied since the last reset.
    pub fn spikes(&self) -> u64 {
        self.spikes
    }

    /// Forget the history.
    pub fn reset(&mut self) {
        self.md = 0.0;
        self.started = false;
        self.spikes = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_a_spike_to_md() {
        let mut s = SpikeReducer::new(2.5).unwrap();
        assert_eq!(s.step(0.0, 0.0), 0.0);
        assert_eq!(s.step(0.1, 0.1), 0.1); // md = 0.1, dp = 0.1 < 0.25
        let out = s.step(0.2, 1.0); // dp = 0.9 >= 0.25 -> step of md
        assert!((out - 0.2).abs() < 1e-15);
        assert_eq!(s.spikes(), 1);
        assert!(SpikeReducer::new(0.0).is_err());
    }
}
