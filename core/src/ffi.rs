//! C ABI. The header is `core/include/delaycomp.h` (kept in the repository;
//! `tests/header.rs` fails when an export here is missing from it).
//!
//! Conventions: opaque handles, `dc_<type>_<verb>` names, a [`DcStatus`]
//! from every fallible call, no partial success (on error, outputs are left
//! untouched), every export inside `catch_unwind` so no panic crosses the
//! boundary, and `dc_filter_free(NULL)` allowed. Buffer lengths are checked
//! against the filter before any slice is formed, so a wrong or huge length is
//! a `Shape` error, never an out-of-bounds access; a buffer of zero length may
//! be NULL; an output buffer that overlaps an input buffer is refused
//! (`Overlap`), and so is a `double*` not aligned for `f64` (`Misaligned`:
//! a slice of misaligned doubles is undefined behaviour; debug builds abort).
#![allow(unsafe_code)]

use std::ffi::{c_char, c_int, CStr};
use std::panic::{catch_unwind, AssertUnwindSafe};

use crate::error::Error;
use crate::filter::Filter;

/// Status of a C call. 0 is success.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DcStatus {
    /// Success.
    Ok = 0,
    /// A required pointer was NULL.
    NullPointer = 1,
    /// The JSON text was not UTF-8.
    Utf8 = 2,
    /// The JSON text did not parse.
    Json = 3,
    /// A design parameter is invalid, or the kind or version is unknown.
    InvalidParameter = 4,
    /// A buffer length does not match the filter.
    Shape = 5,
    /// A caller-supplied (text or value) buffer is too small.
    BufferTooSmall = 6,
    /// An internal error (a caught panic); the handle should be freed.
    Internal = 7,
    /// An output buffer overlaps an input buffer (in-place processing is not
    /// supported: a delay line would read inputs it has already overwritten).
    Overlap = 8,
    /// A `double` buffer is not aligned for `double`.
    Misaligned = 9,
}

/// Opaque filter handle.
pub struct DcFilter(Filter);

fn status_of(e: &Error) -> DcStatus {
    match e {
        Error::Json { .. } => DcStatus::Json,
        Error::Shape(_) => DcStatus::Shape,
        _ => DcStatus::InvalidParameter,
    }
}

/// Copy `msg` NUL-terminated into `buf` (truncating), if `buf` is not NULL.
unsafe fn write_msg(buf: *mut c_char, len: usize, msg: &str) {
    if buf.is_null() || len == 0 {
        return;
    }
    let bytes = msg.as_bytes();
    // Truncate at a character boundary, so the C string stays valid UTF-8.
    let mut n = bytes.len().min(len - 1);
    while !msg.is_char_boundary(n) {
        n -= 1;
    }
    std::ptr::copy_nonoverlapping(bytes.as_ptr() as *const c_char, buf, n);
    *buf.add(n) = 0;
}

fn guard(f: impl FnOnce() -> DcStatus) -> DcStatus {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or(DcStatus::Internal)
}

/// Run `f`, returning `fallback` if it panics (for exports without a status).
fn guard_or<T>(fallback: T, f: impl FnOnce() -> T) -> T {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or(fallback)
}

/// Most doubles a slice may hold (its byte size must fit an `isize`).
const MAX_SLICE_LEN: usize = isize::MAX as usize / std::mem::size_of::<f64>();

/// True when `p` is not aligned for `f64`.
fn misaligned(p: *const f64) -> bool {
    !(p as usize).is_multiple_of(std::mem::align_of::<f64>())
}

/// True when `[a, a + na)` and `[b, b + nb)` (in doubles) share memory.
fn overlaps(a: *const f64, na: usize, b: *const f64, nb: usize) -> bool {
    if na == 0 || nb == 0 {
        return false;
    }
    let (a0, b0) = (a as usize, b as usize);
    let sz = std::mem::size_of::<f64>();
    a0 < b0.saturating_add(nb.saturating_mul(sz)) && b0 < a0.saturating_add(na.saturating_mul(sz))
}

/// Build a filter from a NUL-terminated JSON design for `channels` channels.
/// On success `*out` owns a new handle, to be released with `dc_filter_free`.
/// On failure `*out` is unchanged and, if `err` is not NULL, a message naming
/// the parameter (or JSON line and column) is written to `err` (at most
/// `err_len` bytes, NUL-terminated).
///
/// # Safety
/// `json` must be a valid C string; `out` a valid pointer; `err` NULL or
/// writable for `err_len` bytes.
#[no_mangle]
pub unsafe extern "C" fn dc_filter_new(
    json: *const c_char,
    channels: usize,
    out: *mut *mut DcFilter,
    err: *mut c_char,
    err_len: usize,
) -> DcStatus {
    guard(|| {
        if json.is_null() || out.is_null() {
            write_msg(err, err_len, "json and out must not be NULL");
            return DcStatus::NullPointer;
        }
        let text = match CStr::from_ptr(json).to_str() {
            Ok(t) => t,
            Err(e) => {
                write_msg(err, err_len, &format!("JSON design is not UTF-8: {e}"));
                return DcStatus::Utf8;
            }
        };
        match Filter::from_json(text, channels) {
            Ok(f) => {
                *out = Box::into_raw(Box::new(DcFilter(f)));
                DcStatus::Ok
            }
            Err(e) => {
                write_msg(err, err_len, &e.to_string());
                status_of(&e)
            }
        }
    })
}

/// Release a handle. NULL is allowed and ignored.
///
/// # Safety
/// `f` must be NULL or a handle from `dc_filter_new` not yet freed.
#[no_mangle]
pub unsafe extern "C" fn dc_filter_free(f: *mut DcFilter) {
    guard_or((), || {
        if !f.is_null() {
            drop(Box::from_raw(f));
        }
    })
}

/// One frame: `x` holds `n_x = channels * n_inputs` values, channel-major
/// (`x[ch * n_inputs + i]`); writes `n_out = channels * n_outputs` outputs
/// (`n_outputs` = 1 except for the pose kinds, see `dc_filter_n_outputs`).
///
/// # Safety
/// `f` a live handle; `x` readable for `n_x` doubles; `out` writable for `n_out`.
#[no_mangle]
pub unsafe extern "C" fn dc_filter_step(
    f: *mut DcFilter,
    x: *const f64,
    n_x: usize,
    out: *mut f64,
    n_out: usize,
) -> DcStatus {
    guard(|| {
        if f.is_null() {
            return DcStatus::NullPointer;
        }
        let filt = &mut (*f).0;
        // Lengths first: no slice is formed from a length the filter does not
        // expect (a huge one would read out of bounds).
        let nc = filt.channels();
        if n_x != nc * filt.inputs().len() || n_out != nc * filt.n_outputs() {
            return DcStatus::Shape;
        }
        if x.is_null() || out.is_null() {
            return DcStatus::NullPointer;
        }
        if misaligned(x) || misaligned(out) {
            return DcStatus::Misaligned;
        }
        if overlaps(x, n_x, out, n_out) {
            return DcStatus::Overlap;
        }
        let xs = std::slice::from_raw_parts(x, n_x);
        let os = std::slice::from_raw_parts_mut(out, n_out);
        match filt.step(xs, os) {
            Ok(()) => DcStatus::Ok,
            Err(e) => status_of(&e),
        }
    })
}

/// Many frames: `signals[i]` points at `n_samples * channels` doubles of input
/// `i`, sample-major (`signals[i][k * channels + ch]`); `out` receives
/// `n_samples * channels * n_outputs` doubles in the same layout
/// (`out[(k * channels + ch) * n_outputs + j]`).
///
/// # Safety
/// `f` a live handle; `signals` an array of `n_signals` valid pointers, each
/// readable for `n_samples * channels` doubles; `out` writable for
/// `n_samples * channels * n_outputs`.
#[no_mangle]
pub unsafe extern "C" fn dc_filter_process(
    f: *mut DcFilter,
    signals: *const *const f64,
    n_signals: usize,
    n_samples: usize,
    out: *mut f64,
) -> DcStatus {
    guard(|| {
        if f.is_null() {
            return DcStatus::NullPointer;
        }
        let filt = &mut (*f).0;
        let len = match n_samples.checked_mul(filt.channels()) {
            Some(l) if l <= MAX_SLICE_LEN => l,
            _ => return DcStatus::Shape,
        };
        if n_signals != filt.inputs().len() {
            return DcStatus::Shape;
        }
        if len == 0 {
            // Nothing to run; the buffers may be NULL.
            return DcStatus::Ok;
        }
        if signals.is_null() || out.is_null() {
            return DcStatus::NullPointer;
        }
        let ptrs = std::slice::from_raw_parts(signals, n_signals);
        if ptrs.iter().any(|p| p.is_null()) {
            return DcStatus::NullPointer;
        }
        let out_len = match len.checked_mul(filt.n_outputs()) {
            Some(l) if l <= MAX_SLICE_LEN => l,
            _ => return DcStatus::Shape,
        };
        if misaligned(out) || ptrs.iter().any(|p| misaligned(*p)) {
            return DcStatus::Misaligned;
        }
        if ptrs.iter().any(|p| overlaps(*p, len, out, out_len)) {
            return DcStatus::Overlap;
        }
        let mut sl: [&[f64]; crate::filter::MAX_INPUTS] = [&[]; crate::filter::MAX_INPUTS];
        for (i, p) in ptrs.iter().enumerate() {
            sl[i] = std::slice::from_raw_parts(*p, len);
        }
        let os = std::slice::from_raw_parts_mut(out, out_len);
        match filt.process(&sl[..n_signals], os) {
            Ok(()) => DcStatus::Ok,
            Err(e) => status_of(&e),
        }
    })
}

/// Forget all history.
///
/// # Safety
/// `f` a live handle.
#[no_mangle]
pub unsafe extern "C" fn dc_filter_reset(f: *mut DcFilter) -> DcStatus {
    guard(|| {
        if f.is_null() {
            return DcStatus::NullPointer;
        }
        (*f).0.reset();
        DcStatus::Ok
    })
}

/// Number of input signals per channel (0 for NULL).
///
/// # Safety
/// `f` NULL or a live handle.
#[no_mangle]
pub unsafe extern "C" fn dc_filter_n_inputs(f: *const DcFilter) -> usize {
    guard_or(0, || if f.is_null() { 0 } else { (*f).0.inputs().len() })
}

/// Outputs per channel and frame: 1, or 7 for the pose kinds (qw, qx, qy,
/// qz, px, py, pz); 0 for NULL.
///
/// # Safety
/// `f` NULL or a live handle.
#[no_mangle]
pub unsafe extern "C" fn dc_filter_n_outputs(f: *const DcFilter) -> usize {
    guard_or(0, || if f.is_null() { 0 } else { (*f).0.n_outputs() })
}

/// Number of channels (0 for NULL).
///
/// # Safety
/// `f` NULL or a live handle.
#[no_mangle]
pub unsafe extern "C" fn dc_filter_channels(f: *const DcFilter) -> usize {
    guard_or(0, || if f.is_null() { 0 } else { (*f).0.channels() })
}

/// Non-finite input samples replaced by the last finite value (0 for NULL).
///
/// # Safety
/// `f` NULL or a live handle.
#[no_mangle]
pub unsafe extern "C" fn dc_filter_nonfinite_count(f: *const DcFilter) -> u64 {
    guard_or(0, || if f.is_null() { 0 } else { (*f).0.nonfinite_count() })
}

/// Finite input samples beyond the design's `max_abs` replaced by the last
/// accepted value (0 for NULL).
///
/// # Safety
/// `f` NULL or a live handle.
#[no_mangle]
pub unsafe extern "C" fn dc_filter_rejected_count(f: *const DcFilter) -> u64 {
    guard_or(0, || if f.is_null() { 0 } else { (*f).0.rejected_count() })
}

/// Write the design as NUL-terminated JSON into `buf` (`len` bytes).
/// `*needed` (if not NULL) receives the size including the NUL; with a NULL
/// or too small `buf` the call returns `BufferTooSmall` and writes nothing.
///
/// # Safety
/// `f` a live handle; `buf` NULL or writable for `len` bytes; `needed` NULL or valid.
#[no_mangle]
pub unsafe extern "C" fn dc_filter_to_json(
    f: *const DcFilter,
    buf: *mut c_char,
    len: usize,
    needed: *mut usize,
) -> DcStatus {
    guard(|| {
        if f.is_null() {
            return DcStatus::NullPointer;
        }
        let text = (*f).0.to_json();
        if !needed.is_null() {
            *needed = text.len() + 1;
        }
        if buf.is_null() || len < text.len() + 1 {
            return DcStatus::BufferTooSmall;
        }
        write_msg(buf, len, &text);
        DcStatus::Ok
    })
}

/// Copy `n` values to `out` under the BufferTooSmall protocol of `dc_filter_to_json`.
unsafe fn write_values(vals: &[f64], out: *mut f64, len: usize, needed: *mut usize) -> DcStatus {
    if !needed.is_null() {
        *needed = vals.len();
    }
    if vals.is_empty() {
        return DcStatus::Ok;
    }
    if out.is_null() || len < vals.len() {
        return DcStatus::BufferTooSmall;
    }
    if misaligned(out) {
        return DcStatus::Misaligned;
    }
    std::ptr::copy_nonoverlapping(vals.as_ptr(), out, vals.len());
    DcStatus::Ok
}

/// The current coefficients of channel `channel` (0-based): theta of an
/// `adaptive` filter after the last frame (`theta[i]` multiplies v(k-i), in
/// seconds), b of `mcfarland`/`extrapolator`, c0..c4 of `state_space_coeff`
/// (of `state_space_scheduled`: those interpolated at the last frame);
/// none (0 values) for other kinds. `*needed` (if not NULL) receives the
/// number of values; with a NULL or too small `out` the call returns
/// `BufferTooSmall` and writes nothing. A channel out of range gives
/// `InvalidParameter`.
///
/// # Safety
/// `f` a live handle; `out` NULL or writable for `len` doubles; `needed` NULL or valid.
#[no_mangle]
pub unsafe extern "C" fn dc_filter_coefficients(
    f: *const DcFilter,
    channel: usize,
    out: *mut f64,
    len: usize,
    needed: *mut usize,
) -> DcStatus {
    guard(|| {
        if f.is_null() {
            return DcStatus::NullPointer;
        }
        match (*f).0.coefficients(channel) {
            Ok(c) => write_values(c, out, len, needed),
            Err(e) => status_of(&e),
        }
    })
}

/// The covariance P of an `adaptive` filter's channel `channel`: m*m values
/// row-major for `rls`/`rls_forgetting`, 1 (the scalar P) for
/// `sa`/`sa_forgetting`, 0 values otherwise. Same buffer protocol as
/// `dc_filter_coefficients`.
///
/// # Safety
/// `f` a live handle; `out` NULL or writable for `len` doubles; `needed` NULL or valid.
#[no_mangle]
pub unsafe extern "C" fn dc_filter_covariance(
    f: *const DcFilter,
    channel: usize,
    out: *mut f64,
    len: usize,
    needed: *mut usize,
) -> DcStatus {
    guard(|| {
        if f.is_null() {
            return DcStatus::NullPointer;
        }
        let filt = &(*f).0;
        let mut buf = [0.0; crate::velocity::MAX_TAPS * crate::velocity::MAX_TAPS];
        match filt.covariance(channel, &mut buf) {
            Ok(n) => write_values(&buf[..n], out, len, needed),
            Err(e) => status_of(&e),
        }
    })
}

/// A static description of a status code. The code is taken as the C
/// `int` the enum is passed as, so an out-of-range value from C (which would
/// be undefined behaviour as a Rust enum) gives "unknown status code".
#[no_mangle]
pub extern "C" fn dc_status_str(s: c_int) -> *const c_char {
    let msg: &'static [u8] = match s {
        0 => b"ok\0",
        1 => b"a required pointer was NULL\0",
        2 => b"JSON text is not UTF-8\0",
        3 => b"JSON text does not parse\0",
        4 => b"invalid design parameter\0",
        5 => b"buffer length does not match the filter\0",
        6 => b"buffer too small\0",
        7 => b"internal error\0",
        8 => b"an output buffer overlaps an input buffer\0",
        9 => b"a double buffer is not aligned for double\0",
        _ => b"unknown status code\0",
    };
    msg.as_ptr() as *const c_char
}

/// The core's version, a static NUL-terminated string.
#[no_mangle]
pub extern "C" fn dc_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr() as *const c_char
}

/// IEEE 1278.1 dead reckoning of one entity state `t` seconds ahead (see
/// `crate::pose::dis_extrapolate`): `model` a NUL-terminated name (`static`,
/// `fpw`, `rpw`, `rvw`, `fvw`, `fpb`, `rpb`, `rvb`, `fvb`); `state` 16
/// doubles `px, py, pz, qw, qx, qy, qz, vx, vy, vz, ax, ay, az, wx, wy, wz`
/// (v and a in world coordinates for the `*w` models, body for `*b`; omega
/// body); `out` receives 7 doubles `qw, qx, qy, qz, px, py, pz`. The
/// quaternion is normalized first (a zero or non-finite one is
/// `InvalidParameter`, as is a non-finite `t` or state value).
///
/// # Safety
/// `model` a valid C string; `state` readable for 16 doubles; `out` writable for 7.
#[no_mangle]
pub unsafe extern "C" fn dc_dis_extrapolate(model: *const c_char, state: *const f64, t: f64, out: *mut f64) -> DcStatus {
    guard(|| {
        if model.is_null() || state.is_null() || out.is_null() {
            return DcStatus::NullPointer;
        }
        let name = match CStr::from_ptr(model).to_str() {
            Ok(n) => n,
            Err(_) => return DcStatus::Utf8,
        };
        let s = std::slice::from_raw_parts(state, 16);
        if overlaps(state, 16, out, 7) {
            return DcStatus::Overlap;
        }
        match crate::pose::dis_extrapolate_state(name, s, t) {
            Ok(o) => {
                std::slice::from_raw_parts_mut(out, 7).copy_from_slice(&o);
                DcStatus::Ok
            }
            Err(e) => status_of(&e),
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ffi::CString;

    fn new(json: &str) -> *mut DcFilter {
        let j = CString::new(json).unwrap();
        let mut f: *mut DcFilter = std::ptr::null_mut();
        let st = unsafe { dc_filter_new(j.as_ptr(), 1, &mut f, std::ptr::null_mut(), 0) };
        assert_eq!(st, DcStatus::Ok);
        f
    }

    #[test]
    fn truncated_messages_stay_utf8() {
        // "a" then two 2-byte characters; room for 2 bytes and the NUL.
        let mut buf = [0x55 as c_char; 3];
        unsafe { write_msg(buf.as_mut_ptr(), 3, "a\u{e9}\u{e9}") };
        let s = unsafe { CStr::from_ptr(buf.as_ptr()) };
        assert_eq!(s.to_str().unwrap(), "a");
        let mut buf = [0x55 as c_char; 4];
        unsafe { write_msg(buf.as_mut_ptr(), 4, "a\u{e9}\u{e9}") };
        assert_eq!(unsafe { CStr::from_ptr(buf.as_ptr()) }.to_str().unwrap(), "a\u{e9}");
    }

    #[test]
    fn coefficients_and_covariance_follow_the_buffer_protocol() {
        let f = new(r#"{"kind":"adaptive","algorithm":"rls","delay_frames":2}"#);
        unsafe {
            for k in 0..50 {
                let t = k as f64 * 0.1;
                let mut o = [0.0];
                assert_eq!(dc_filter_step(f, [t.sin(), t.cos()].as_ptr(), 2, o.as_mut_ptr(), 1), DcStatus::Ok);
            }
            let mut needed = 0usize;
            assert_eq!(dc_filter_coefficients(f, 0, std::ptr::null_mut(), 0, &mut needed), DcStatus::BufferTooSmall);
            assert_eq!(needed, 3);
            let mut small = [7.0; 2];
            assert_eq!(dc_filter_coefficients(f, 0, small.as_mut_ptr(), 2, &mut needed), DcStatus::BufferTooSmall);
            assert_eq!(small, [7.0; 2]); // no partial success
            let mut th = [0.0; 3];
            assert_eq!(dc_filter_coefficients(f, 0, th.as_mut_ptr(), 3, &mut needed), DcStatus::Ok);
            assert_eq!(&th[..], (*f).0.coefficients(0).unwrap());
            assert!(th.iter().any(|x| *x != 0.0));
            assert_eq!(dc_filter_coefficients(f, 1, th.as_mut_ptr(), 3, &mut needed), DcStatus::InvalidParameter);
            let mut p = [0.0; 9];
            assert_eq!(dc_filter_covariance(f, 0, p.as_mut_ptr(), 9, &mut needed), DcStatus::Ok);
            assert_eq!(needed, 9);
            assert_eq!(p[1], p[3]);
            assert_eq!(dc_filter_coefficients(std::ptr::null(), 0, th.as_mut_ptr(), 3, &mut needed), DcStatus::NullPointer);
            dc_filter_free(f);
        }
        // A kind without coefficients reports none, successfully.
        let d = new(r#"{"kind":"delay_line","frames":2}"#);
        unsafe {
            let mut needed = 99usize;
            assert_eq!(dc_filter_coefficients(d, 0, std::ptr::null_mut(), 0, &mut needed), DcStatus::Ok);
            assert_eq!(needed, 0);
            assert_eq!(dc_filter_covariance(d, 0, std::ptr::null_mut(), 0, &mut needed), DcStatus::Ok);
            assert_eq!(needed, 0);
            dc_filter_free(d);
        }
    }
}

