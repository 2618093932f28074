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
//! ignored, so a CLI's `--json` output loads as it is.
//!
//! | kind | required keys | optional keys |
//! |---|---|---|
//! | `delay_line` | `frames` (integer >= 0) | |
//! | `fractional_delay` | `delay_frames` (>= 0) | `method` = `"linear"` |
//! | `pade_delay` | `b`, `a` (z^-1 coefficients, Eq. (2.7)) | |
//! | `leadlag` | `b`, `a` (Eq. (3.8)) | |
//! | `extrapolator` | `delay_s` | |
//! | `mcfarland` | `b` (seconds, 1..16 taps) | |
//! | `spike_reduction` | `inner` (a design) | `mu` (default 2.5) |

use serde_json::{Map, Value};

use crate::delay::{DelayLine, LinearFractionalDelay};
use crate::error::{Error, Result};
use crate::iir::Iir;
use crate::spike::SpikeReducer;
use crate::stage::Stage;
use crate::velocity::VelocityFir;

/// Version of the design format this core writes and the newest it reads.
pub const FORMAT_VERSION: u64 = 1;

/// Default spike threshold mu of Eq. (4.1).
pub const DEFAULT_MU: f64 = 2.5;

/// Parse JSON text into a value, with line and column on error.
pub fn parse(text: &str) -> Result<Value> {
    serde_json::from_str(text).map_err(|e| Error::Json { line: e.line(), column: e.column(), message: e.to_string() })
}

/// Build one channel of the filter a design describes.
pub fn build(design: &Value) -> Result<Stage> {
    let obj = design.as_object().ok_or_else(|| Error::param("design", "must be a JSON object"))?;
    if let Some(v) = obj.get("format_version") {
        let v = v.as_u64().ok_or_else(|| Error::param("format_version", format!("must be a positive integer, got {v}")))?;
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
            let mu = match obj.get("mu") {
                None => DEFAULT_MU,
                Some(_) => get_f64(obj, "mu")?,
            };
            let inner = obj.get("inner").ok_or_else(|| Error::param("inner", "is missing: the predictor to follow"))?;
            let inner = build(inner).map_err(|e| nest("inner", e))?;
            if inner.inputs()[0] != "y" {
                return Err(Error::param("inner", "spike reduction follows a predictor of y, not a delay"));
            }
            Ok(Stage::Spike(Box::new(inner), SpikeReducer::new(mu)?))
        }
        other => Err(Error::UnknownKind(other.to_string())),
    }
}

fn nest(prefix: &str, e: Error) -> Error {
    match e {
        Error::InvalidParameter { name, reason } => Error::InvalidParameter { name: format!("{prefix}.{name}"), reason },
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
        .map(|x| x as usize)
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
    fn json_errors_give_line_and_column() {
        match parse("{\n  \"kind\": }") {
            Err(Error::Json { line, .. }) => assert_eq!(line, 2),
            other => panic!("{other:?}"),
        }
    }
}
