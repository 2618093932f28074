//! A multi-channel filter built from a JSON design: the object behind the
//! Python class and the C handle.
//!
//! # Buffer layouts
//! * [`Filter::step`] takes `channels * n_inputs` values, channel-major:
//!   `x[ch * n_inputs + i]` is input `i` of channel `ch`; it writes
//!   [`Filter::n_outputs`] outputs per channel (`out[ch * n_outputs + j]`).
//! * [`Filter::process`] takes one slice per input signal, each of
//!   `n_samples * channels` values, sample-major: `signal[k * channels + ch]`
//!   (a C-contiguous `(n_samples, channels)` array); it writes the output in
//!   the same layout, with `n_outputs` values per sample and channel:
//!   `out[(k * channels + ch) * n_outputs + j]` (a `(n_samples, channels,
//!   n_outputs)` array).
//!
//! Every scalar kind has one output; the pose kinds ([`crate::pose`]) have
//! seven (the predicted quaternion and position), so the layouts of the
//! scalar kinds are unchanged.
//!
//! # Non-finite samples
//! A NaN or infinite input sample is replaced by the last finite value of the
//! same input on the same channel (0 before the first finite one) before it
//! enters the filter: a dropped sample is held, as a sample-and-hold would.
//! The filter's state therefore stays finite, and finite input never yields a
//! NaN output afterwards. [`Filter::nonfinite_count`] tells how many samples
//! were replaced.
//!
//! Finite is not the same as plausible: a finite sample whose magnitude
//! exceeds the design key `max_abs` (default [`spec::DEFAULT_MAX_ABS`] = 1e9)
//! is rejected and held the same way, and counted by
//! [`Filter::rejected_count`]. So no state ever sees a value near `f64::MAX`
//! (one sample of 8.7e307 used to overflow a lead/lag's state to inf for
//! good), and every sum and product of the kernels stays finite for designs
//! whose gains are finite. A frame in which any input was replaced is a
//! *disturbed* frame: the stage is told ([`Stage::disturb`]) before it runs,
//! and kinds with long memories protect it (adaptive predictors freeze
//! learning while a disturbed sample is in their window; state-space
//! predictors restart their integral at the next clean frame; spike
//! reduction restarts its output tracking). What each kind does, and in how
//! many frames it matches a fresh filter after any input, is tabled in
//! `docs/robustness.md` and checked by the fuzz campaign (`make fuzz`).
//!
//! # Memory
//! All state is allocated at construction; `step`, `process` and `reset`
//! never allocate (`tests/no_alloc.rs`). A channel count whose state would
//! exceed [`MAX_STATE_BYTES`] is refused with an error naming `channels`.

use serde_json::Value;

use crate::error::{Error, Result};
use crate::spec;
use crate::stage::{Inputs, Stage};

/// Most input signals any filter takes (y, dy, ddy, u; seven for the pose
/// kinds: qw, qx, qy, qz, px, py, pz; ten with a gyro's wx, wy, wz).
pub const MAX_INPUTS: usize = 10;

/// Largest channel count a filter accepts.
pub const MAX_CHANNELS: usize = 1 << 20;

/// Most designs in one `bank`.
pub const MAX_BANK: usize = 256;

/// Largest state, in bytes over all channels, a filter may allocate (2 GiB).
/// A larger request is refused with an error naming `channels`: an allocation
/// failure would abort the host process, which the C ABI promises never to do.
pub const MAX_STATE_BYTES: usize = 1 << 31;

#[derive(Debug, Clone)]
struct Channel {
    stage: Stage,
    held: [f64; MAX_INPUTS],
}

/// A filter design with one state per channel.
#[derive(Debug, Clone)]
pub struct Filter {
    design: Value,
    channels: Vec<Channel>,
    inputs: Inputs,
    n_outputs: usize,
    nonfinite: u64,
    max_abs: f64,
    rejected: u64,
}

impl Filter {
    /// Build from JSON text.
    pub fn from_json(text: &str, channels: usize) -> Result<Self> {
        Self::from_value(spec::parse(text)?, channels)
    }

    /// Build from a parsed design.
    pub fn from_value(design: Value, channels: usize) -> Result<Self> {
        if channels == 0 || channels > MAX_CHANNELS {
            return Err(Error::param("channels", format!("must be in 1..={MAX_CHANNELS}, got {channels}")));
        }
        if design.get("kind").and_then(|k| k.as_str()) == Some("bank") {
            return Self::bank(design, channels);
        }
        let stage = spec::build(&design)?;
        let max_abs = spec::max_abs(&design)?;
        let inputs = stage.inputs();
        let n_outputs = stage.n_outputs();
        debug_assert!(inputs.len() <= MAX_INPUTS);
        let per_channel = std::mem::size_of::<Channel>() + stage.heap_bytes();
        let total = per_channel.checked_mul(channels).filter(|t| *t <= MAX_STATE_BYTES);
        if total.is_none() {
            return Err(Error::param(
                "channels",
                format!(
                    "{channels} channel(s) of this design need {per_channel} bytes of state each, more than the core's limit of {MAX_STATE_BYTES} bytes in all"
                ),
            ));
        }
        let ch = Channel { stage, held: [0.0; MAX_INPUTS] };
        let mut all = Vec::new();
        all.try_reserve_exact(channels)
            .map_err(|_| Error::param("channels", format!("cannot allocate the state of {channels} channel(s)")))?;
        all.resize(channels, ch);
        let mut design = design;
        spec::drop_bulky_unused_keys(&mut design);
        if let Some(obj) = design.as_object_mut() {
            obj.entry("format_version").or_insert(Value::from(spec::FORMAT_VERSION));
        }
        Ok(Filter { design, channels: all, inputs, n_outputs, nonfinite: 0, max_abs, rejected: 0 })
    }

    /// A bank: one design per channel (`{"kind": "bank", "channels": [d0, d1, ...],
    /// "names": [...]}`), e.g. one tuned predictor per axis. `channels` must be 1
    /// (take the bank's size) or the bank's size. The bank's inputs are the
    /// longest of its designs' (each design's inputs are a prefix of
    /// `y, dy, ddy, u`, and a channel reads only its own): a bank of delays
    /// (input `x`) cannot mix with predictors (input `y`...).
    fn bank(mut design: Value, channels: usize) -> Result<Self> {
        let list = design
            .get("channels")
            .ok_or_else(|| Error::param("channels", "is missing: the bank's list of designs, one per channel"))?
            .as_array()
            .ok_or_else(|| Error::param("channels", "must be a list of designs"))?;
        if list.is_empty() || list.len() > MAX_BANK {
            return Err(Error::param("channels", format!("a bank holds 1..={MAX_BANK} designs, got {}", list.len())));
        }
        if channels != 1 && channels != list.len() {
            return Err(Error::param(
                "channels",
                format!("a bank of {} designs runs {} channels; pass 1 or {}, got {channels}", list.len(), list.len(), list.len()),
            ));
        }
        if let Some(names) = design.get("names") {
            let ok = names.as_array().is_some_and(|a| a.len() == list.len() && a.iter().all(|n| n.is_string()));
            if !ok {
                return Err(Error::param("names", format!("must be a list of {} strings, one per design", list.len())));
            }
        }
        let max_abs = spec::max_abs(&design)?;
        let mut all = Vec::new();
        all.try_reserve_exact(list.len()).map_err(|_| Error::param("channels", "cannot allocate the bank"))?;
        let mut inputs: Inputs = &[];
        let mut n_outputs = 0usize;
        let mut bytes = 0usize;
        for (i, d) in list.iter().enumerate() {
            let key = format!("channels[{i}]");
            if d.get("kind").and_then(|k| k.as_str()) == Some("bank") {
                return Err(Error::param(format!("{key}.kind"), "a bank cannot hold a bank"));
            }
            let stage = spec::build(d).map_err(|e| spec::nest(&key, e))?;
            let own = stage.inputs();
            let (long, short) = if own.len() >= inputs.len() { (own, inputs) } else { (inputs, own) };
            if long[..short.len()] != *short {
                return Err(Error::param(key, format!("takes inputs {own:?}, which do not go with the bank's {inputs:?}")));
            }
            if n_outputs != 0 && stage.n_outputs() != n_outputs {
                return Err(Error::param(key, format!("writes {} outputs, the bank's other designs {n_outputs}", stage.n_outputs())));
            }
            n_outputs = stage.n_outputs();
            inputs = long;
            bytes = bytes.saturating_add(std::mem::size_of::<Channel>() + stage.heap_bytes());
            all.push(Channel { stage, held: [0.0; MAX_INPUTS] });
        }
        if bytes > MAX_STATE_BYTES {
            return Err(Error::param("channels", format!("the bank's state needs {bytes} bytes, more than {MAX_STATE_BYTES}")));
        }
        if let Some(obj) = design.as_object_mut() {
            obj.entry("format_version").or_insert(Value::from(spec::FORMAT_VERSION));
        }
        Ok(Filter { design, channels: all, inputs, n_outputs, nonfinite: 0, max_abs, rejected: 0 })
    }

    /// The design as JSON text (with `format_version`).
    pub fn to_json(&self) -> String {
        self.design.to_string()
    }

    /// The design's `kind`.
    pub fn kind(&self) -> &str {
        self.design.get("kind").and_then(|k| k.as_str()).unwrap_or("")
    }

    /// Names of the input signals, in order.
    pub fn inputs(&self) -> Inputs {
        self.inputs
    }

    /// Outputs per channel and sample: 1, or 7 for the pose kinds.
    pub fn n_outputs(&self) -> usize {
        self.n_outputs
    }

    /// Number of independent channels.
    pub fn channels(&self) -> usize {
        self.channels.len()
    }

    /// Non-finite input samples replaced since construction or `reset`.
    pub fn nonfinite_count(&self) -> u64 {
        self.nonfinite
    }

    /// Finite input samples rejected (held) because their magnitude exceeded
    /// `max_abs`, since construction or `reset`.
    pub fn rejected_count(&self) -> u64 {
        self.rejected
    }

    /// The bound on |input| above which a finite sample is rejected and held.
    pub fn max_abs(&self) -> f64 {
        self.max_abs
    }

    /// Frames at which spike reduction acted, summed over channels.
    pub fn spike_count(&self) -> u64 {
        self.channels.iter().map(|c| c.stage.spikes()).sum()
    }

    /// The change detector's state of `channel`: `[statistic, threshold,
    /// reference variance, alarms, armed]` (see [`Stage::detector_state`]);
    /// None for kinds without a detector.
    pub fn detector_state(&self, channel: usize) -> Result<Option<[f64; 5]>> {
        Ok(self.channel(channel)?.stage.detector_state())
    }

    fn channel(&self, channel: usize) -> Result<&Channel> {
        self.channels.get(channel).ok_or_else(|| {
            Error::param("channel", format!("must be in 0..{}, got {channel}", self.channels.len()))
        })
    }

    /// Current coefficients of `channel`: theta of an adaptive predictor (after
    /// the last frame), b of a McFarland, c0..c4 of `state_space_coeff`; empty
    /// for kinds without coefficients (see [`Stage::coefficients`]).
    pub fn coefficients(&self, channel: usize) -> Result<&[f64]> {
        Ok(self.channel(channel)?.stage.coefficients())
    }

    /// Number of coefficients [`Filter::coefficients`] returns (same for every channel).
    pub fn n_coefficients(&self) -> usize {
        self.channels[0].stage.coefficients().len()
    }

    /// Length of the covariance [`Filter::covariance`] writes: m*m for RLS,
    /// 1 for stochastic approximation, 0 otherwise.
    pub fn covariance_len(&self) -> usize {
        self.channels[0].stage.covariance_len()
    }

    /// Write the adaptive predictor's covariance P of `channel` (row-major) into
    /// `out`, which must hold [`Filter::covariance_len`] values.
    pub fn covariance(&self, channel: usize, out: &mut [f64]) -> Result<usize> {
        let ch = self.channel(channel)?;
        let n = ch.stage.covariance_len();
        if out.len() < n {
            return Err(Error::Shape(format!("covariance has {n} values, buffer holds {}", out.len())));
        }
        Ok(ch.stage.covariance(out))
    }

    /// Forget all history of every channel.
    pub fn reset(&mut self) {
        for c in &mut self.channels {
            c.stage.reset();
            c.held = [0.0; MAX_INPUTS];
        }
        self.nonfinite = 0;
        self.rejected = 0;
    }

    #[inline]
    fn step_channel(ch: &mut Channel, guard: Guard<'_>, x: impl Iterator<Item = f64>, out: &mut [f64]) {
        let mut buf = [0.0; MAX_INPUTS];
        let mut n = 0;
        let mut disturbed = false;
        for (i, v) in x.enumerate() {
            // `!(|v| <= max_abs)` is also true for NaN.
            if v.abs() <= guard.max_abs {
                ch.held[i] = v;
            } else {
                disturbed = true;
                if v.is_finite() {
                    *guard.rejected += 1;
                } else {
                    *guard.nonfinite += 1;
                }
            }
            buf[i] = ch.held[i];
            n = i + 1;
        }
        if disturbed {
            ch.stage.disturb();
        }
        ch.stage.step_into(&buf[..n], out)
    }

    /// One frame for every channel (layout in the module docs).
    pub fn step(&mut self, x: &[f64], out: &mut [f64]) -> Result<()> {
        let ni = self.inputs.len();
        let nc = self.channels.len();
        if x.len() != ni * nc {
            return Err(Error::Shape(format!(
                "step needs {ni} input(s) {:?} x {nc} channel(s) = {} values, got {}",
                self.inputs,
                ni * nc,
                x.len()
            )));
        }
        let no = self.n_outputs;
        if out.len() != nc * no {
            return Err(Error::Shape(format!("step writes {} output(s), buffer holds {}", nc * no, out.len())));
        }
        for (c, (ch, o)) in self.channels.iter_mut().zip(out.chunks_exact_mut(no)).enumerate() {
            Self::step_channel(ch, Guard { max_abs: self.max_abs, nonfinite: &mut self.nonfinite, rejected: &mut self.rejected }, x[c * ni..(c + 1) * ni].iter().copied(), o);
        }
        Ok(())
    }

    /// Check `signals` and `out` for [`Filter::process`]; returns the frame count.
    fn check_signals(&self, signals: &[&[f64]], len: usize) -> Result<usize> {
        let ni = self.inputs.len();
        let nc = self.channels.len();
        if signals.len() != ni {
            return Err(Error::Shape(format!("process needs {ni} signal(s) {:?}, got {}", self.inputs, signals.len())));
        }
        if !len.is_multiple_of(nc) {
            return Err(Error::Shape(format!("output length {len} is not a multiple of {nc} channel(s)")));
        }
        for (i, s) in signals.iter().enumerate() {
            if s.len() != len {
                return Err(Error::Shape(format!(
                    "signal '{}' has {} values, the output {len}",
                    self.inputs[i],
                    s.len()
                )));
            }
        }
        Ok(len / nc)
    }

    /// Many frames (layout in the module docs).
    pub fn process(&mut self, signals: &[&[f64]], out: &mut [f64]) -> Result<()> {
        let no = self.n_outputs;
        if !out.len().is_multiple_of(no) {
            return Err(Error::Shape(format!("output length {} is not a multiple of {no} output(s)", out.len())));
        }
        let n = self.check_signals(signals, out.len() / no)?;
        let nc = self.channels.len();
        // Fast path: one channel runs the kind's block form (the same arithmetic
        // as stepping, without the per-sample hold logic) on every run of
        // GUARD_BLOCK frames whose inputs are all within max_abs, and steps the
        // others. Guarding block by block keeps the scan's data in L1 for the
        // kernel (one pass over memory, not two), and a stray NaN costs one
        // block of stepping, not the whole record.
        if nc == 1 && n > 0 {
            let ni = signals.len();
            let ch = &mut self.channels[0];
            // Longer blocks mean fewer per-block costs (the dispatch, the
            // fused guard's saved state, a delay line's ring update, the
            // state-space integral's frames stepped up to a chunk boundary).
            // Kinds of one or two inputs take longer blocks (their inputs and
            // output still fit L1), and so does the state-space form (see
            // `Stage::long_blocks`).
            let block = if ch.stage.long_blocks() { 4 * GUARD_BLOCK } else { (4 * GUARD_BLOCK / ni.max(1)).clamp(GUARD_BLOCK, 4 * GUARD_BLOCK) };
            let mut k0 = 0;
            while k0 < n {
                let k1 = (k0 + block).min(n);
                let mut part: [&[f64]; MAX_INPUTS] = [&[]; MAX_INPUTS];
                for (p, s) in part.iter_mut().zip(signals) {
                    *p = &s[k0..k1];
                }
                let o = &mut out[k0 * no..k1 * no];
                // The kinds with a fused guard check while they compute (one
                // pass over memory); the others are scanned, then run.
                let ran = ch.stage.process_block_within(&part[..ni], o, self.max_abs)
                    || (block_within(signals, k0, k1, self.max_abs) && {
                        ch.stage.process_block(&part[..ni], o);
                        true
                    });
                if ran {
                    for (h, s) in ch.held.iter_mut().zip(signals) {
                        *h = s[k1 - 1];
                    }
                } else {
                    for k in k0..k1 {
                        Self::step_channel(ch, Guard { max_abs: self.max_abs, nonfinite: &mut self.nonfinite, rejected: &mut self.rejected }, signals.iter().map(|s| s[k]), &mut out[k * no..(k + 1) * no]);
                    }
                }
                k0 = k1;
            }
            return Ok(());
        }
        for k in 0..n {
            for (c, ch) in self.channels.iter_mut().enumerate() {
                let idx = k * nc + c;
                let o = &mut out[idx * no..(idx + 1) * no];
                Self::step_channel(ch, Guard { max_abs: self.max_abs, nonfinite: &mut self.nonfinite, rejected: &mut self.rejected }, signals.iter().map(|s| s[idx]), o);
            }
        }
        Ok(())
    }

    /// [`Filter::process`] that also records the coefficients after every
    /// frame: `history[(k * channels + ch) * n_coef + i]` is coefficient `i` of
    /// channel `ch` after frame `k` (`n_coef` = [`Filter::n_coefficients`]),
    /// i.e. the theta that produced `out[k * channels + ch]`.
    pub fn process_with_coefficients(&mut self, signals: &[&[f64]], out: &mut [f64], history: &mut [f64]) -> Result<()> {
        let nc = self.channels.len();
        let ncoef = self.n_coefficients();
        if history.len() != out.len() * ncoef {
            return Err(Error::Shape(format!(
                "coefficient history needs {} values ({} outputs x {ncoef} coefficients), got {}",
                out.len() * ncoef,
                out.len(),
                history.len()
            )));
        }
        if self.channels.iter().any(|c| c.stage.coefficients().len() != ncoef) {
            return Err(Error::Shape("coefficient history needs the same number of coefficients on every channel; this bank's designs differ".into()));
        }
        if ncoef == 0 {
            return self.process(signals, out);
        }
        let len = out.len();
        self.check_signals(signals, len)?;
        for k in 0..len / nc {
            for (c, ch) in self.channels.iter_mut().enumerate() {
                let idx = k * nc + c;
                Self::step_channel(ch, Guard { max_abs: self.max_abs, nonfinite: &mut self.nonfinite, rejected: &mut self.rejected }, signals.iter().map(|s| s[idx]), &mut out[idx..idx + 1]);
                history[idx * ncoef..(idx + 1) * ncoef].copy_from_slice(ch.stage.coefficients());
            }
        }
        Ok(())
    }
}

/// The input guard of one frame: the bound and the counters it updates.
struct Guard<'a> {
    max_abs: f64,
    nonfinite: &'a mut u64,
    rejected: &'a mut u64,
}

/// Frames per guarded block of [`Filter::process`]: its inputs (up to 10
/// signals) and outputs stay in L1 between the guard's scan and the kernel.
const GUARD_BLOCK: usize = 256;

/// True when every input of frames `k0..k1` has `|x| <= max_abs`. First a
/// cheap sufficient test, two operations per value: the rounded sum of
/// non-negative terms is never below any of its terms (rounding is
/// monotone), so `sum |x| <= max_abs` implies every `|x| <= max_abs`, and a
/// NaN or infinity makes the sum fail the comparison. Only a block of large
/// values (or a bad one) pays for the exact test, [`all_within`].
fn block_within(signals: &[&[f64]], k0: usize, k1: usize, max_abs: f64) -> bool {
    let total: f64 = signals.iter().map(|s| abs_sum(&s[k0..k1])).sum();
    total <= max_abs || signals.iter().all(|s| all_within(&s[k0..k1], max_abs))
}

/// `sum |x|` in sixteen lanes (so that it vectorizes, and so that the
/// lanes' dependent adds overlap: eight lanes were four chains of two-wide
/// adds, bound by the add's latency). NaN if any x is NaN, infinite if any
/// is; never below any |x| (whatever the order of the additions).
#[inline]
pub(crate) fn abs_sum(s: &[f64]) -> f64 {
    const L: usize = 16;
    let mut acc = [0.0f64; L];
    let chunks = s.chunks_exact(L);
    let rest = chunks.remainder();
    for c in chunks {
        for j in 0..L {
            acc[j] += c[j].abs();
        }
    }
    for (j, &x) in rest.iter().enumerate() {
        acc[j] += x.abs();
    }
    // Lanes j and j + 2, + 4, ... first (vertical adds of adjacent pairs,
    // which keeps the vectorizer's lanes as they are), then the two halves.
    let mut t = [0.0f64; 2];
    for j in 0..2 {
        t[j] = ((acc[j] + acc[j + 2]) + (acc[j + 4] + acc[j + 6])) + ((acc[j + 8] + acc[j + 10]) + (acc[j + 12] + acc[j + 14]));
    }
    t[0] + t[1]
}


/// True when every value has `|x| <= max_abs` (false for NaN, whose
/// comparisons are false); branch-free so that it vectorizes: one compare and
/// one OR per value into four lanes of flags.
fn all_within(s: &[f64], max_abs: f64) -> bool {
    let mut bad = [0u64; 4];
    let chunks = s.chunks_exact(4);
    let rest = chunks.remainder();
    for c in chunks {
        for j in 0..4 {
            bad[j] |= !(c[j].abs() <= max_abs) as u64;
        }
    }
    for &x in rest {
        bad[0] |= !(x.abs() <= max_abs) as u64;
    }
    bad == [0; 4]
}

/// True when every value is finite; branch-free so that it vectorizes
/// (`x * 0.0` is NaN exactly for NaN and infinite x).
#[cfg(test)]
fn all_finite(s: &[f64]) -> bool {
    let mut acc = [0.0f64; 8];
    let chunks = s.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for j in 0..8 {
            acc[j] += c[j] * 0.0;
        }
    }
    for (j, &x) in rest.iter().enumerate() {
        acc[j] += x * 0.0;
    }
    acc.iter().all(|a| *a == 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn channels_are_independent_and_layouts_agree() {
        let design = r#"{"kind":"mcfarland","b":[2.9979,-5.5197,2.7219]}"#;
        let mut two = Filter::from_json(design, 2).unwrap();
        let mut one = Filter::from_json(design, 1).unwrap();
        let n = 50;
        let y: Vec<f64> = (0..2 * n).map(|i| (i as f64 * 0.37).sin()).collect();
        let v: Vec<f64> = (0..2 * n).map(|i| (i as f64 * 0.21).cos()).collect();
        let mut out2 = vec![0.0; 2 * n];
        two.process(&[&y, &v], &mut out2).unwrap();
        // Channel 1 alone, stepped.
        for k in 0..n {
            let mut o = [0.0];
            one.step(&[y[2 * k + 1], v[2 * k + 1]], &mut o).unwrap();
            assert!((o[0] - out2[2 * k + 1]).abs() < 1e-15);
        }
    }

    #[test]
    fn all_finite_finds_every_nonfinite_position() {
        for n in [0usize, 1, 7, 8, 9, 33] {
            let v: Vec<f64> = (0..n).map(|i| i as f64 - 3.0).collect();
            assert!(all_finite(&v));
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                for pos in 0..n {
                    let mut w = v.clone();
                    w[pos] = bad;
                    assert!(!all_finite(&w), "n {n} pos {pos}");
                }
            }
        }
    }

    #[test]
    fn block_within_is_exact_on_both_of_its_paths() {
        // Small values take the sum test, large ones the exact test; a NaN,
        // an infinity or one value beyond the bound fails either way.
        for base in [0.5, 90.0] {
            let a = vec![base; 300];
            let b = vec![-base; 300];
            assert!(block_within(&[&a, &b], 0, 300, 100.0));
            for bad in [f64::NAN, f64::INFINITY, -f64::INFINITY, 100.5, -1e300] {
                for pos in [0, 7, 8, 150, 299] {
                    let mut w = b.clone();
                    w[pos] = bad;
                    assert!(!block_within(&[&a, &w], 0, 300, 100.0), "base {base} pos {pos} {bad}");
                    assert!(block_within(&[&a, &w], pos + 1, 300, 100.0) || pos == 299);
                }
            }
        }
        assert!(block_within(&[&[100.0, -100.0]], 0, 2, 100.0));
    }

    #[test]
    fn all_within_finds_every_position_beyond_the_bound() {
        for n in [0usize, 1, 7, 8, 9, 33] {
            let v: Vec<f64> = (0..n).map(|i| i as f64 - 3.0).collect();
            assert!(all_within(&v, 100.0));
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 100.5, -1e300] {
                for pos in 0..n {
                    let mut w = v.clone();
                    w[pos] = bad;
                    assert!(!all_within(&w, 100.0), "n {n} pos {pos} {bad}");
                }
            }
        }
        assert!(all_within(&[100.0, -100.0], 100.0));
    }

    #[test]
    fn nonfinite_is_held_and_counted() {
        let mut f = Filter::from_json(r#"{"kind":"delay_line","frames":1}"#, 1).unwrap();
        let x = [1.0, f64::NAN, 3.0, f64::INFINITY];
        let mut out = [0.0; 4];
        f.process(&[&x], &mut out).unwrap();
        assert_eq!(out, [1.0, 1.0, 1.0, 3.0]);
        assert_eq!(f.nonfinite_count(), 2);
    }

    #[test]
    fn coefficient_history_matches_stepping() {
        let design = r#"{"kind":"adaptive","algorithm":"rls","delay_frames":3}"#;
        let mut a = Filter::from_json(design, 2).unwrap();
        let mut b = Filter::from_json(design, 2).unwrap();
        let n = 40;
        let y: Vec<f64> = (0..2 * n).map(|i| (i as f64 * 0.05).sin()).collect();
        let v: Vec<f64> = (0..2 * n).map(|i| (i as f64 * 0.05).cos()).collect();
        let mut out = vec![0.0; 2 * n];
        let mut hist = vec![0.0; 2 * n * 3];
        a.process_with_coefficients(&[&y, &v], &mut out, &mut hist).unwrap();
        for k in 0..n {
            let mut o = [0.0; 2];
            b.step(&[y[2 * k], v[2 * k], y[2 * k + 1], v[2 * k + 1]], &mut o).unwrap();
            assert_eq!(o[1], out[2 * k + 1]);
            assert_eq!(b.coefficients(1).unwrap(), &hist[(2 * k + 1) * 3..(2 * k + 2) * 3]);
        }
        assert!(a.coefficients(2).is_err());
        assert_eq!(a.covariance_len(), 9);
        let mut p = [0.0; 9];
        assert_eq!(a.covariance(0, &mut p).unwrap(), 9);
        assert!(a.covariance(0, &mut [0.0; 2]).is_err());
        let mut bad = vec![0.0; 5];
        assert!(a.process_with_coefficients(&[&y, &v], &mut out, &mut bad).is_err());
    }

    #[test]
    fn bank_runs_one_design_per_channel() {
        let roll = r#"{"kind":"mcfarland","b":[0.1,-0.05]}"#;
        let pitch = r#"{"kind":"adaptive","algorithm":"rls","delay_frames":3}"#;
        let bank = format!(r#"{{"kind":"bank","names":["roll","pitch"],"channels":[{roll},{pitch}]}}"#);
        let mut b = Filter::from_json(&bank, 1).unwrap();
        assert_eq!(b.channels(), 2);
        assert_eq!(b.inputs(), &["y", "dy"]);
        let mut r = Filter::from_json(roll, 1).unwrap();
        let mut p = Filter::from_json(pitch, 1).unwrap();
        for k in 0..60 {
            let (y0, v0, y1, v1) = ((k as f64 * 0.1).sin(), (k as f64 * 0.1).cos(), (k as f64 * 0.07).cos(), -(k as f64 * 0.07).sin());
            let mut o = [0.0; 2];
            b.step(&[y0, v0, y1, v1], &mut o).unwrap();
            let (mut a, mut c) = ([0.0], [0.0]);
            r.step(&[y0, v0], &mut a).unwrap();
            p.step(&[y1, v1], &mut c).unwrap();
            assert_eq!(o, [a[0], c[0]]);
        }
        // a state-space channel widens the inputs; the others read their prefix
        let ss = r#"{"kind":"state_space_coeff","c":[1,0.1,0,0,0],"frame_s":0.02}"#;
        let wide = Filter::from_json(&format!(r#"{{"kind":"bank","channels":[{roll},{ss}]}}"#), 2).unwrap();
        assert_eq!(wide.inputs(), &["y", "dy", "ddy", "u"]);
        let err = |t: &str| Filter::from_json(t, 1).unwrap_err().to_string();
        assert!(err(r#"{"kind":"bank","channels":[]}"#).contains("'channels'"));
        assert!(err(&format!(r#"{{"kind":"bank","channels":[{roll},{{"kind":"delay_line","frames":2}}]}}"#)).contains("'channels[1]'"));
        assert!(err(&format!(r#"{{"kind":"bank","channels":[{roll},{{"kind":"mcfarland"}}]}}"#)).contains("'channels[1].b'"));
        assert!(err(&format!(r#"{{"kind":"bank","names":["a"],"channels":[{roll},{roll}]}}"#)).contains("'names'"));
        assert!(Filter::from_json(&bank, 3).is_err());
        assert!(b.process_with_coefficients(&[&[0.0; 2], &[0.0; 2]], &mut [0.0; 2], &mut [0.0; 6]).is_err());
    }

    #[test]
    fn shape_errors() {
        let mut f = Filter::from_json(r#"{"kind":"extrapolator","delay_s":0.1}"#, 1).unwrap();
        let mut o = [0.0];
        assert!(matches!(f.step(&[1.0], &mut o), Err(Error::Shape(_))));
        assert!(Filter::from_json(r#"{"kind":"extrapolator","delay_s":0.1}"#, 0).is_err());
    }
}
