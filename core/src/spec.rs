//! JSON designs: the one serialized form of a filter, read alike by Python and C.
//!
//! A design is one flat JSON object:
//!
//! ```json
//! {"kind": "mcfarland", "format_version": 1, "b": [2.9979, -5.5197, 2.7219],
//!  "delay_s": 0.2, "frame_s": 0.016}
//! ```
//!
//! `kind` selects the filter and the keys it needs; `format_version` (default 1)
//! guards against designs from a newer release. Keys a kind does not use (for
//! example the design information `w_m` or `phi_m_deg` printed by the CLI) are
//! ignored, so a CLI's `--json` output loads as it is; a [`crate::Filter`]
//! keeps the small ones for `to_json` and drops any whose JSON text exceeds
//! [`MAX_UNUSED_KEY_BYTES`] (a handle does not hold megabytes it never reads).
//! A key given twice in one object is refused (JSON leaves its meaning open),
//! as is nesting deeper than serde_json's limit of 128.
//!
//! Every kind also takes `max_abs` (default [`DEFAULT_MAX_ABS`] = 1e9, any
//! positive number up to 1.7976931348623157e308): a finite input sample with
//! a larger magnitude is rejected and held like a NaN (see
//! [`crate::filter`]); only the top-level design's `max_abs` counts.
//!
//! | kind | required keys | optional keys |
//! |---|---|---|
//! | `delay_line` | `frames` (integer, 0..=65536) | |
//! | `fractional_delay` | `delay_frames` (0 <= d < 65536) | `method` = `"linear"` |
//! | `pade_delay` | `b`, `a` (z^-1 coefficients, Eq. (2.7)) | |
//! | `leadlag` | `b`, `a` (Eq. (3.8)) | |
//! | `extrapolator` | `delay_s` | |
//! | `mcfarland` | `b` (seconds, 1..16 taps) | |
//! | `spike_reduction` | `inner` (a design) | `mu` (default 2.5), `md_window_frames` (default 1800; 0 = the report's all-time max), `max_limited_frames` (default 240; 0 = no limit) |
//! | `adaptive` | `algorithm`, `delay_frames` (integer >= 1) | `taps` (default 3, max 16), `options` (below) |
//! | `state_space_coeff` | `c` (5 numbers), `frame_s` (> 0) | `weights` (5 numbers; when present they weight the regressors and `c` only records the report's c0..c4), `integral_u_weight` (1), `integral_y_weight` (0), `integral_init` (0), `integral_leak_s` (none: the integral leaks with this time constant, so it forgets any history) |
//! | `state_space` | `phi` (n x n, n <= 8), `psi_b` (n), `c_out` (n), `state_map` (n x 5), `frame_s` | as `state_space_coeff` |
//! | `bank` | `channels` (a list of designs, one per channel, e.g. per axis) | `names` (one string per design) |
//! | `pose_constant_velocity`, `pose_desp`, `pose_kalman`, `pose_dis`, `pose_tangent` | see [`crate::pose`] | |
//! | `change_detecting` | `inner` (an `adaptive` design) | `variance_ratio` (4), `threshold` or `false_alarm_frames` (216000), `block_frames` (inner `delay_frames`), `z_max`, `memory_frames` (600), `warmup_frames` (120), `holdoff_frames` (60), `restart` (`"covariance"`, `"batch"`, `"none"`), `reset_delta` (inner delta); see [`crate::change`] |
//! | `state_space_scheduled` | `schedule` (2..=32 increasing breakpoints of the scheduling variable), `c` (one row of 5 per breakpoint), `frame_s` | `integral_u_weight`, `integral_y_weight` (one per breakpoint; 1 and 0), `integral_init` (0), `integral_leak_s`, `schedule_variable` (name and unit, informational); see [`crate::scheduled`] |
//!
//! Inputs: delays take `x`; lead/lag `y`; `extrapolator`, `mcfarland` and
//! `adaptive` take `y, dy`; `state_space_coeff` and `state_space` take
//! `y, dy, ddy, u` and form the regressors `r = [y, dy, ddy, u, I]`, with `I`
//! the trapezoidal integral of `integral_u_weight * u + integral_y_weight * y`
//! starting at `integral_init` ([`crate::statespace`]). Pose kinds take
//! `qw, qx, qy, qz, px, py, pz` and write seven outputs (the predicted pose).
//! `state_space_scheduled` takes `y, dy, ddy, u, s`, `s` the scheduling
//! variable ([`crate::scheduled`]).
//!
//! A `bank` is built by [`crate::filter::Filter`] itself (one stage per
//! channel); its inputs are the longest of its designs' inputs.
//!
//! `adaptive` algorithms (Eqs. (4.14)-(4.28), [`crate::adaptive`]): `rls`,
//! `rls_forgetting`, `kaczmarz`, `sa`, `sa_forgetting`, `lms`,
//! `robbins_monro`. `options` keys and defaults (a key that does not apply to
//! the algorithm is an error naming it):
//!
//! | option | algorithms | default | meaning |
//! |---|---|---|---|
//! | `lambda` | `rls_forgetting`, `sa_forgetting` | 0.99 | forgetting factor in (0, 1] |
//! | `delta` | `rls*`, `sa*` | 1e-3 | P(0) = I/delta |
//! | `p_max` | `rls*`, `sa*` | m/delta (RLS, cap on trace P), 1/delta (SA, cap on P) | covariance cap against wind-up |
//! | `mu` | `lms` | 0.05 | gain 1/gamma of Eq. (4.24) |
//! | `relaxation` | `kaczmarz` | 1 | step in (0, 2) |
//! | `regularizer` | `kaczmarz` | 1e-9 | added to j^T j |
//! | `gain_a`, `gain_b`, `gain_c` | `robbins_monro` | 1, 1, 1 | eps_k = a/(k+b)^c, c in (0.5, 1] |
//! | `theta_max` | all | 100 | bound on each coefficient, s |
//! | `min_excitation` | all | 0 | update only when j^T j > this |
//! | `init` | all | `"p0"` | `"p0"`: theta = 0, P = I/delta; `"batch"`: least squares at the first well-conditioned k0 |
//! | `batch_rcond` | all | 1e-6 | conditioning the batch start waits for |
//!
//! # Recovery after any input
//! After any input (non-finite, beyond `max_abs`, or finite garbage), once
//! finite input of normal size resumes, every kind's output is finite at
//! once; within the frames below it equals (to 1e-6 relative) a fresh filter
//! fed the same tail. Checked by `make fuzz` (`core/examples/fuzz.rs`); the
//! measured table is in `docs/robustness.md`.
//!
//! | kind | what protects it | frames to match a fresh filter |
//! |---|---|---|
//! | `delay_line` | input guard (`max_abs`, hold) | `frames` (exact) |
//! | `fractional_delay` | input guard | `floor(delay_frames) + 1` (exact) |
//! | `pade_delay`, `leadlag` | input guard; a stable IIR forgets geometrically | `order + (log10(G max_abs / s) + 6) / -log10(rho)`, rho the pole radius, G the peak gain, s the signal's scale |
//! | `extrapolator`, `mcfarland` | input guard | taps - 1 (exact) |
//! | `spike_reduction` | input guard; md is the max of the last `md_window_frames` \|dy\|; the output re-anchors at the prediction after `max_limited_frames` limited frames in a row, and restarts there after a disturbed frame | after a disturbance from a fresh start: inner's settling + 1 + 2 `max_limited_frames`; else `md_window_frames` + 1 + that |
//! | `adaptive` (all) | input guard; no learning while a disturbed sample is in the window (n + m frames) | 0 after non-finite or rejected input from a fresh start (exact); after history, theta/P are exactly those before the disturbance |
//! | `adaptive` (all), after normal history or finite garbage | what was learnt is memory by design: `rls`, `sa`, `robbins_monro` keep it (decreasing gains), `rls_forgetting`, `sa_forgetting`, `lms`, `kaczmarz` forget it only as fast as the excitation of every direction allows | not bounded; output finite, \|theta_i\| <= `theta_max`, P capped (measured in `docs/robustness.md`) |
//! | `state_space_coeff`, `state_space` | input guard; the integral restarts at `integral_init` at the first clean frame after a disturbed one | 0 after non-finite or rejected input (exact); after finite garbage: with `integral_leak_s` = tau, `(ln(max_abs T/s) + 14) tau / T`; without it, only when the integral weights are 0 |
//! | `state_space_scheduled` | as `state_space_coeff`; a garbage scheduling input only selects a (clamped) row | as `state_space_coeff` |
//! | `pose_*` | input guard (per component; a quaternion of norm < 1e-9 is replaced by the last valid one); a non-finite prediction restarts the estimator | `pose_constant_velocity` 1, `pose_dis` (`rvw`) 2, `pose_tangent` (McFarland) taps, `pose_desp` as `k (1 - alpha)^k` decays (80 at alpha 0.5), `pose_kalman` at its closed-loop pole (400 measured-with-margin for the fuzz design) |
//! | `bank` | each channel as its design | the largest of its designs' bounds |

use serde_json::{Map, Value};

use crate::adaptive::{Adaptive, Config as AdaptiveConfig};
use crate::delay::{DelayLine, LinearFractionalDelay};
use crate::statespace::{Integral, StateSpaceCoeff, StateSpaceFull};
use crate::error::{Error, Result};
use crate::iir::Iir;
use crate::spike::SpikeReducer;
use crate::stage::Stage;
use crate::velocity::VelocityFir;

/// Version of the design format this core writes and the newest it reads.
pub const FORMAT_VERSION: u64 = 1;

/// Default spike threshold mu of Eq. (4.1).
pub const DEFAULT_MU: f64 = 2.5;

/// Default bound on |input| (key `max_abs`): a finite sample beyond it is
/// rejected and held. Nine decades above unit-scale signals (ECEF position
/// in feet is 2.1e7); raise it for signals in larger units.
pub const DEFAULT_MAX_ABS: f64 = 1e9;

/// Unused keys whose JSON text is longer than this are not kept in a
/// [`crate::Filter`]'s design.
pub const MAX_UNUSED_KEY_BYTES: usize = 1024;

/// Parse JSON text into a value, with line and column on error; a key given
/// twice in one object is an error.
pub fn parse(text: &str) -> Result<Value> {
    use serde::de::DeserializeSeed;
    let json_err = |e: serde_json::Error| Error::Json { line: e.line(), column: e.column(), message: e.to_string() };
    let mut de = serde_json::Deserializer::from_str(text);
    let v = crate::json::NoDuplicates.deserialize(&mut de).map_err(json_err)?;
    de.end().map_err(json_err)?;
    Ok(v)
}

/// The design's `max_abs` (default [`DEFAULT_MAX_ABS`]).
pub fn max_abs(design: &Value) -> Result<f64> {
    let Some(obj) = design.as_object() else { return Ok(DEFAULT_MAX_ABS) };
    let m = get_f64_or(obj, "max_abs", DEFAULT_MAX_ABS)?;
    if m <= 0.0 {
        return Err(Error::param("max_abs", format!("must be > 0, got {m}")));
    }
    Ok(m)
}

/// Keys each kind of this file reads (besides `kind`, `format_version` and
/// `max_abs`); `None` for kinds not listed here, whose keys are all kept.
fn used_keys(kind: &str) -> Option<&'static [&'static str]> {
    const INTEGRAL: [&str; 5] = ["frame_s", "integral_u_weight", "integral_y_weight", "integral_init", "integral_leak_s"];
    Some(match kind {
        "delay_line" => &["frames"],
        "fractional_delay" => &["delay_frames", "method"],
        "pade_delay" | "leadlag" => &["b", "a"],
        "extrapolator" => &["delay_s"],
        "mcfarland" => &["b"],
        "spike_reduction" => &["inner", "mu", "md_window_frames", "max_limited_frames"],
        "adaptive" => &["algorithm", "delay_frames", "taps", "options"],
        "state_space_coeff" => {
            const K: [&str; 7] = ["c", "weights", INTEGRAL[0], INTEGRAL[1], INTEGRAL[2], INTEGRAL[3], INTEGRAL[4]];
            &K
        }
        "state_space" => {
            const K: [&str; 9] = ["phi", "psi_b", "c_out", "state_map", INTEGRAL[0], INTEGRAL[1], INTEGRAL[2], INTEGRAL[3], INTEGRAL[4]];
            &K
        }
        "state_space_scheduled" => {
            const K: [&str; 8] = ["schedule", "c", INTEGRAL[0], INTEGRAL[1], INTEGRAL[2], INTEGRAL[3], INTEGRAL[4], "schedule_variable"];
            &K
        }
        _ => return None,
    })
}

/// Drop the keys a known kind does not read whose JSON text is longer than
/// [`MAX_UNUSED_KEY_BYTES`] (also in a nested `inner`), so that a handle does
/// not keep megabytes of design information it never uses.
pub fn drop_bulky_unused_keys(design: &mut Value) {
    let Some(obj) = design.as_object_mut() else { return };
    let Some(used) = obj.get("kind").and_then(|k| k.as_str()).and_then(used_keys) else { return };
    obj.retain(|k, v| {
        matches!(k.as_str(), "kind" | "format_version" | "max_abs")
            || used.contains(&k.as_str())
            || serde_json::to_string(v).is_ok_and(|t| t.len() <= MAX_UNUSED_KEY_BYTES)
    });
    if let Some(inner) = obj.get_mut("inner") {
        drop_bulky_unused_keys(inner);
    }
}

/// Build one channel of the filter a design describes.
pub fn build(design: &Value) -> Result<Stage> {
    let obj = design.as_object().ok_or_else(|| Error::param("design", "must be a JSON object"))?;
    if let Some(v) = obj.get("format_version") {
        let v = v.as_u64().ok_or_else(|| Error::param("format_version", format!("must be a non-negative integer, got {v}")))?;
        if v > FORMAT_VERSION {
            return Err(Error::UnsupportedVersion(v));
        }
    }
    let kind = obj
        .get("kind")
        .ok_or_else(|| Error::param("kind", "is missing"))?
        .as_str()
        .ok_or_else(|| Error::param("kind", "must be a string"))?;
    match kind {
        "delay_line" => {
            let frames = get_uint(obj, "frames")?;
            Ok(Stage::Delay(DelayLine::new(frames)?))
        }
        "fractional_delay" => {
            match obj.get("method").map(|m| m.as_str()) {
                None | Some(Some("linear")) => {}
                Some(other) => {
                    return Err(Error::param("method", format!("unknown fractional-delay method {other:?}; use \"linear\" here and kind \"pade_delay\" for Eq. (2.7)")))
                }
            }
            Ok(Stage::LinearDelay(LinearFractionalDelay::new(get_f64(obj, "delay_frames")?)?))
        }
        "pade_delay" => Ok(Stage::PadeDelay(Iir::new(&get_vec(obj, "b")?, &get_vec(obj, "a")?)?)),
        "leadlag" => Ok(Stage::LeadLag(Iir::new(&get_vec(obj, "b")?, &get_vec(obj, "a")?)?)),
        "extrapolator" => Ok(Stage::Velocity(VelocityFir::extrapolator(get_f64(obj, "delay_s")?)?)),
        "mcfarland" => Ok(Stage::Velocity(VelocityFir::new(&get_vec(obj, "b")?)?)),
        "spike_reduction" => {
            let mu = get_f64_or(obj, "mu", DEFAULT_MU)?;
            let window = match obj.get("md_window_frames") {
                None | Some(Value::Null) => crate::spike::DEFAULT_MD_WINDOW_FRAMES,
                Some(_) => get_uint(obj, "md_window_frames")?,
            };
            let inner = obj.get("inner").ok_or_else(|| Error::param("inner", "is missing: the predictor to follow"))?;
            let inner = build(inner).map_err(|e| nest("inner", e))?;
            if inner.inputs()[0] != "y" {
                return Err(Error::param("inner", "spike reduction follows a predictor of y, not a delay"));
            }
            let settle = inner.settle_frames();
            let max_limited = match obj.get("max_limited_frames") {
                None | Some(Value::Null) => crate::spike::DEFAULT_MAX_LIMITED_FRAMES,
                Some(_) => get_uint(obj, "max_limited_frames")?,
            };
            let reducer = SpikeReducer::with_window(mu, window)?.with_settle(settle).with_max_limited_frames(max_limited)?;
            Ok(Stage::Spike(Box::new(inner), reducer))
        }
        "adaptive" => Ok(Stage::Adaptive(Box::new(Adaptive::new(AdaptiveConfig::from_json(obj)?)))),
        "change_detecting" => Ok(Stage::Change(Box::new(crate::change::ChangeDetecting::from_json(obj)?))),
        "state_space_coeff" => {
            // `weights`, when present, are the regressor weights and `c` is the
            // report's c0..c4 (they differ for a 3rd-order model, Eq. (4.43),
            // whose c2 multiplies the integral of y).
            let c = if obj.contains_key("weights") { get_vec(obj, "weights")? } else { get_vec(obj, "c")? };
            Ok(Stage::StateSpaceCoeff(StateSpaceCoeff::new(&c, integral(obj)?)?))
        }
        "state_space" => {
            let phi = get_matrix(obj, "phi")?;
            let map = get_matrix(obj, "state_map")?;
            let f = StateSpaceFull::new(&phi, &get_vec(obj, "psi_b")?, &get_vec(obj, "c_out")?, &map, integral(obj)?)?;
            Ok(Stage::StateSpace(Box::new(f)))
        }
        "state_space_scheduled" => Ok(Stage::Scheduled(Box::new(crate::scheduled::from_json(obj)?))),
        "bank" => Err(Error::param("kind", "a bank (one design per channel) is a whole filter and cannot be nested")),
        pose if pose.starts_with("pose_") => match crate::pose::PosePredictor::from_json(pose, obj) {
            Some(p) => Ok(Stage::Pose(Box::new(p?))),
            None => Err(Error::UnknownKind(pose.to_string())),
        },
        other => Err(Error::UnknownKind(other.to_string())),
    }
}

fn integral(obj: &Map<String, Value>) -> Result<Integral> {
    let i = Integral::new(
        get_f64(obj, "frame_s")?,
        get_f64_or(obj, "integral_u_weight", 1.0)?,
        get_f64_or(obj, "integral_y_weight", 0.0)?,
        get_f64_or(obj, "integral_init", 0.0)?,
    )?;
    match obj.get("integral_leak_s") {
        None | Some(Value::Null) => Ok(i),
        Some(_) => i.with_leak(get_f64(obj, "integral_leak_s")?),
    }
}

/// A required matrix: an array of rows, each an array of finite numbers.
pub fn get_matrix(obj: &Map<String, Value>, key: &str) -> Result<Vec<Vec<f64>>> {
    let v = obj.get(key).ok_or_else(|| Error::param(key, "is missing"))?;
    let rows = v.as_array().ok_or_else(|| Error::param(key, format!("must be a nested list (rows), got {v}")))?;
    rows.iter()
        .enumerate()
        .map(|(i, row)| {
            let r = row.as_array().ok_or_else(|| Error::param(key, format!("row {i} must be a list of numbers, got {row}")))?;
            r.iter()
                .enumerate()
                .map(|(j, x)| {
                    let f = x.as_f64().ok_or_else(|| Error::param(key, format!("element [{i}][{j}] must be a number, got {x}")))?;
                    if f.is_finite() {
                        Ok(f)
                    } else {
                        Err(Error::param(key, format!("element [{i}][{j}] is not finite")))
                    }
                })
                .collect()
        })
        .collect()
}

/// Prefix the parameter an error names with `prefix` (`inner.delay_s`).
pub fn nest(prefix: &str, e: Error) -> Error {
    match e {
        Error::InvalidParameter { name, reason } => Error::InvalidParameter { name: format!("{prefix}.{name}"), reason },
        Error::UnknownKind(k) => Error::param(format!("{prefix}.kind"), format!("unknown filter kind {k:?}")),
        Error::UnsupportedVersion(v) => Error::param(
            format!("{prefix}.format_version"),
            format!("{v} is newer than this core reads ({FORMAT_VERSION})"),
        ),
        other => other,
    }
}

/// A required finite number.
pub fn get_f64(obj: &Map<String, Value>, key: &str) -> Result<f64> {
    let v = obj.get(key).ok_or_else(|| Error::param(key, "is missing"))?;
    let x = v.as_f64().ok_or_else(|| Error::param(key, format!("must be a number, got {v}")))?;
    if !x.is_finite() {
        return Err(Error::param(key, format!("must be finite, got {x}")));
    }
    Ok(x)
}

/// An optional finite number with a default.
pub fn get_f64_or(obj: &Map<String, Value>, key: &str, default: f64) -> Result<f64> {
    match obj.get(key) {
        None | Some(Value::Null) => Ok(default),
        Some(_) => get_f64(obj, key),
    }
}

/// A required non-negative integer.
pub fn get_uint(obj: &Map<String, Value>, key: &str) -> Result<usize> {
    let v = obj.get(key).ok_or_else(|| Error::param(key, "is missing"))?;
    v.as_u64()
        .and_then(|x| usize::try_from(x).ok())
        .ok_or_else(|| Error::param(key, format!("must be a non-negative integer, got {v}")))
}

/// A required array of finite numbers.
pub fn get_vec(obj: &Map<String, Value>, key: &str) -> Result<Vec<f64>> {
    let v = obj.get(key).ok_or_else(|| Error::param(key, "is missing"))?;
    let arr = v.as_array().ok_or_else(|| Error::param(key, format!("must be an array of numbers, got {v}")))?;
    arr.iter()
        .enumerate()
        .map(|(i, x)| {
            let f = x.as_f64().ok_or_else(|| Error::param(key, format!("element {i} must be a number, got {x}")))?;
            if f.is_finite() {
                Ok(f)
            } else {
                Err(Error::param(key, format!("element {i} is not finite")))
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(text: &str) -> String {
        build(&parse(text).unwrap()).unwrap_err().to_string()
    }

    #[test]
    fn errors_name_the_parameter() {
        assert!(err(r#"{"kind":"extrapolator","delay_s":-1}"#).contains("'delay_s'"));
        assert!(err(r#"{"kind":"mcfarland","b":[1,"x"]}"#).contains("'b'"));
        assert!(err(r#"{"kind":"warp"}"#).contains("unknown filter kind"));
        assert!(err(r#"{"kind":"delay_line","frames":2,"format_version":9}"#).contains("format_version"));
        assert!(err(r#"{"kind":"spike_reduction","inner":{"kind":"extrapolator"}}"#).contains("'inner.delay_s'"));
        assert!(err(r#"{"kind":"spike_reduction","mu":0,"inner":{"kind":"extrapolator","delay_s":0.1}}"#).contains("'mu'"));
        assert!(err(r#"{"kind":"delay_line","frames":1.5}"#).contains("'frames'"));
    }

    #[test]
    fn new_kinds_name_their_keys() {
        assert!(err(r#"{"kind":"adaptive","algorithm":"rls"}"#).contains("'delay_frames'"));
        assert!(err(r#"{"kind":"adaptive","delay_frames":3}"#).contains("'algorithm'"));
        assert!(err(r#"{"kind":"adaptive","algorithm":"sa","delay_frames":3,"taps":0}"#).contains("'taps'"));
        assert!(err(r#"{"kind":"adaptive","algorithm":"sa","delay_frames":3,"options":{"mu":1}}"#).contains("'options.mu'"));
        assert!(err(r#"{"kind":"adaptive","algorithm":"sa","delay_frames":3,"options":{"init":"x"}}"#).contains("'options.init'"));
        assert!(err(r#"{"kind":"adaptive","algorithm":"sa","delay_frames":3,"options":[1]}"#).contains("'options'"));
        assert!(err(r#"{"kind":"state_space_coeff","c":[1,2,3,4],"frame_s":0.1}"#).contains("'c'"));
        assert!(err(r#"{"kind":"state_space_coeff","c":[1,2,3,4,5]}"#).contains("'frame_s'"));
        assert!(err(r#"{"kind":"state_space_coeff","c":[1,2,3,4,5],"frame_s":0.1,"integral_init":"a"}"#).contains("'integral_init'"));
        let full = r#""psi_b":[0],"c_out":[1],"state_map":[[1,0,0,0,0]],"frame_s":0.1"#;
        assert!(err(&format!(r#"{{"kind":"state_space","phi":[[1,"x"]],{full}}}"#)).contains("'phi'"));
        assert!(err(&format!(r#"{{"kind":"state_space","phi":1,{full}}}"#)).contains("'phi'"));
        assert!(build(&parse(&format!(r#"{{"kind":"state_space","phi":[[1]],{full}}}"#)).unwrap()).is_ok());
        assert!(err(r#"{"kind":"state_space","phi":[[1]],"psi_b":[0],"c_out":[1],"state_map":[[1,0]],"frame_s":0.1}"#).contains("'state_map'"));
    }

    #[test]
    fn json_errors_give_line_and_column() {
        match parse("{\n  \"kind\": }") {
            Err(Error::Json { line, .. }) => assert_eq!(line, 2),
            other => panic!("{other:?}"),
        }
    }
}
