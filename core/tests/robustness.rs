//! Guarantees of the runtime core that cut across kinds: the C ABI never
//! panics, aborts or reads out of bounds on bad sizes; block processing equals
//! stepping bit for bit (fast and slow paths, after reset, empty blocks);
//! finite input never yields a non-finite output; errors name the parameter.
#![allow(unsafe_code)]

use std::ffi::{CStr, CString};
use std::ptr::{null, null_mut};

use delaycomp::ffi::*;
use delaycomp::Filter;

mod common;
use common::vectors;

fn new(json: &str, channels: usize) -> *mut DcFilter {
    let j = CString::new(json).unwrap();
    let mut f: *mut DcFilter = null_mut();
    let mut err = [0 as std::ffi::c_char; 256];
    let st = unsafe { dc_filter_new(j.as_ptr(), channels, &mut f, err.as_mut_ptr(), err.len()) };
    assert_eq!(st, DcStatus::Ok, "{:?}", unsafe { CStr::from_ptr(err.as_ptr()) });
    f
}

const MCF: &str = r#"{"kind":"mcfarland","b":[2.9979,-5.5197,2.7219]}"#;

#[test]
fn step_with_a_huge_length_is_a_shape_error_not_an_out_of_bounds_read() {
    let f = new(MCF, 1);
    let x = [1.0, 2.0];
    let mut o = [0.0];
    unsafe {
        assert_eq!(dc_filter_step(f, x.as_ptr(), usize::MAX, o.as_mut_ptr(), 1), DcStatus::Shape);
        assert_eq!(dc_filter_step(f, x.as_ptr(), 2, o.as_mut_ptr(), usize::MAX), DcStatus::Shape);
        // A zero length is never a frame; NULL with it is a shape error too.
        assert_eq!(dc_filter_step(f, null(), 0, o.as_mut_ptr(), 1), DcStatus::Shape);
        assert_eq!(dc_filter_step(f, null(), 2, o.as_mut_ptr(), 1), DcStatus::NullPointer);
        assert_eq!(o, [0.0]);
        dc_filter_free(f);
    }
}

#[test]
fn process_with_a_huge_frame_count_is_a_shape_error() {
    let f = new(MCF, 1);
    let (y, v) = ([1.0; 4], [0.5; 4]);
    let sig = [y.as_ptr(), v.as_ptr()];
    let mut o = [0.0; 4];
    unsafe {
        // n_samples * channels fits a usize but not a slice of doubles.
        assert_eq!(dc_filter_process(f, sig.as_ptr(), 2, usize::MAX / 4, o.as_mut_ptr()), DcStatus::Shape);
        assert_eq!(dc_filter_process(f, sig.as_ptr(), 2, usize::MAX, o.as_mut_ptr()), DcStatus::Shape);
        dc_filter_free(f);
    }
    let g = new(MCF, 3);
    unsafe {
        assert_eq!(dc_filter_process(g, sig.as_ptr(), 2, usize::MAX / 2, o.as_mut_ptr()), DcStatus::Shape);
        dc_filter_free(g);
    }
}

#[test]
fn process_of_zero_frames_accepts_null_buffers() {
    let f = new(MCF, 2);
    unsafe {
        assert_eq!(dc_filter_process(f, null(), 2, 0, null_mut()), DcStatus::Ok);
        let sig = [null::<f64>(), null()];
        assert_eq!(dc_filter_process(f, sig.as_ptr(), 2, 0, null_mut()), DcStatus::Ok);
        // The signal count is still checked.
        assert_eq!(dc_filter_process(f, null(), 1, 0, null_mut()), DcStatus::Shape);
        assert_eq!(dc_filter_process(null_mut(), null(), 2, 0, null_mut()), DcStatus::NullPointer);
        // With frames to run, NULL is an error.
        let mut o = [0.0; 2];
        assert_eq!(dc_filter_process(f, sig.as_ptr(), 2, 1, o.as_mut_ptr()), DcStatus::NullPointer);
        assert_eq!(dc_filter_process(f, null(), 2, 1, o.as_mut_ptr()), DcStatus::NullPointer);
        dc_filter_free(f);
    }
}

#[test]
fn output_overlapping_an_input_is_rejected() {
    // In-place processing would read inputs the filter already overwrote (and
    // is undefined behaviour for the Rust slices); it is refused.
    let f = new(r#"{"kind":"delay_line","frames":2}"#, 1);
    let mut buf = [1.0, 2.0, 3.0, 4.0, 5.0];
    let before = buf;
    unsafe {
        let p = buf.as_mut_ptr();
        let sig = [p as *const f64];
        assert_eq!(dc_filter_process(f, sig.as_ptr(), 1, 5, p), DcStatus::Overlap);
        assert_eq!(dc_filter_process(f, sig.as_ptr(), 1, 4, p.add(1)), DcStatus::Overlap);
        assert_eq!(dc_filter_step(f, p, 1, p, 1), DcStatus::Overlap);
        assert_eq!(buf, before);
        // Adjacent, non-overlapping buffers are fine.
        let sig = [p as *const f64];
        assert_eq!(dc_filter_process(f, sig.as_ptr(), 1, 2, p.add(2)), DcStatus::Ok);
        assert_eq!(&buf[2..4], &[1.0, 1.0]);
        dc_filter_free(f);
    }
}

#[test]
fn status_strings_cover_unknown_codes() {
    for code in [0, 5, 8, 42, -1] {
        let s = unsafe { CStr::from_ptr(dc_status_str(code)) }.to_str().unwrap();
        assert!(!s.is_empty());
    }
    assert_eq!(unsafe { CStr::from_ptr(dc_status_str(42)) }.to_str().unwrap(), "unknown status code");
    assert_eq!(unsafe { CStr::from_ptr(dc_status_str(DcStatus::Overlap as i32)) }.to_str().unwrap(), "an output buffer overlaps an input buffer");
}

#[test]
fn channel_counts_whose_state_would_not_fit_memory_are_refused() {
    // 2^20 channels of a 65536-frame delay line would need 512 GiB: refused
    // with an error naming `channels` instead of aborting on allocation.
    let e = Filter::from_json(r#"{"kind":"delay_line","frames":65536}"#, 1 << 20).unwrap_err().to_string();
    assert!(e.contains("'channels'"), "{e}");
    let e = Filter::from_json(r#"{"kind":"adaptive","algorithm":"rls","delay_frames":60000}"#, 1 << 16).unwrap_err().to_string();
    assert!(e.contains("'channels'"), "{e}");
    let inner = r#"{"kind":"spike_reduction","inner":{"kind":"adaptive","algorithm":"sa","delay_frames":60000}}"#;
    assert!(Filter::from_json(inner, 1 << 16).is_err());
    // Ordinary sizes still build.
    assert!(Filter::from_json(r#"{"kind":"delay_line","frames":65536}"#, 16).is_ok());
    assert!(Filter::from_json(MCF, 1 << 12).is_ok());
    let j = CString::new(r#"{"kind":"delay_line","frames":65536}"#).unwrap();
    let mut f: *mut DcFilter = null_mut();
    let mut err = [0 as std::ffi::c_char; 256];
    let st = unsafe { dc_filter_new(j.as_ptr(), 1 << 20, &mut f, err.as_mut_ptr(), err.len()) };
    assert_eq!(st, DcStatus::InvalidParameter);
    assert!(f.is_null());
}

#[test]
fn errors_name_the_offending_parameter() {
    let e = |t: &str| Filter::from_json(t, 1).unwrap_err().to_string();
    assert!(e(r#"{"kind":"fractional_delay","delay_frames":65536}"#).contains("'delay_frames'"));
    assert!(Filter::from_json(r#"{"kind":"fractional_delay","delay_frames":65535.5}"#, 1).is_ok());
    assert!(e(r#"{"kind":"spike_reduction","inner":{"kind":"warp"}}"#).contains("'inner.kind'"));
    assert!(e(r#"{"kind":"leadlag","b":[1],"a":[1,0,0,0,0,0,0,0,0,0,0]}"#).contains("'a'"));
    // Normalizing by a tiny a[0] must not leave an infinite coefficient.
    assert!(e(r#"{"kind":"leadlag","b":[1e10],"a":[1e-300]}"#).contains("'b'"));
}


/// Step the filter through `inputs[.][a..b]` frame by frame.
fn stepped(f: &mut Filter, inputs: &[Vec<f64>], a: usize, b: usize) -> Vec<f64> {
    let mut x = vec![0.0; inputs.len()];
    (a..b)
        .map(|k| {
            for i in 0..inputs.len() {
                x[i] = inputs[i][k];
            }
            let mut o = [0.0];
            f.step(&x, &mut o).unwrap();
            o[0]
        })
        .collect()
}

#[test]
fn blocks_equal_steps_bit_for_bit_for_every_kind() {
    // Blocks of uneven sizes, including empty ones and ones shorter than any
    // history; some blocks carry a NaN (slow path), the others are finite
    // (fast path), so the held values must carry across both; a reset in the
    // middle must restart both alike.
    let cuts = [0usize, 0, 1, 2, 2, 5, 17, 40, 41, 90, 150, 151, 300];
    for (name, design, clean) in vectors() {
        let mut inputs = clean.clone();
        let n = inputs[0].len().min(300);
        for x in &mut inputs {
            x.truncate(n);
        }
        // Poison a few samples inside chosen blocks.
        for (i, k) in [(0usize, 3usize), (inputs.len() - 1, 45), (0, 120), (0, 150)] {
            if k < n {
                inputs[i][k] = if k % 2 == 0 { f64::NAN } else { f64::INFINITY };
            }
        }
        let mut blocks = Filter::from_json(&design, 1).unwrap();
        let mut steps = Filter::from_json(&design, 1).unwrap();
        for round in 0..2 {
            let mut got = Vec::new();
            let mut want = Vec::new();
            for w in cuts.windows(2) {
                let (a, b) = (w[0].min(n), w[1].min(n));
                let sl: Vec<&[f64]> = inputs.iter().map(|x| &x[a..b]).collect();
                let mut out = vec![0.0; b - a];
                blocks.process(&sl, &mut out).unwrap();
                got.extend(out);
                want.extend(stepped(&mut steps, &inputs, a, b));
            }
            assert_eq!(got.len(), want.len());
            for (k, (g, s)) in got.iter().zip(&want).enumerate() {
                assert!(g.to_bits() == s.to_bits(), "{name} round {round}: frame {k}: block {g} vs step {s}");
                assert!(g.is_finite(), "{name}: non-finite output at {k}");
            }
            assert_eq!(blocks.nonfinite_count(), steps.nonfinite_count(), "{name}");
            assert_eq!(blocks.spike_count(), steps.spike_count(), "{name}");
            assert_eq!(blocks.coefficients(0).unwrap(), steps.coefficients(0).unwrap(), "{name}");
            blocks.reset();
            steps.reset();
        }
    }
}

#[test]
fn non_finite_first_samples_are_held_at_zero_and_outputs_stay_finite() {
    for (name, design, inputs) in vectors() {
        let n = inputs[0].len().min(200);
        let mut f = Filter::from_json(&design, 1).unwrap();
        let mut x = vec![0.0; inputs.len()];
        for k in 0..n {
            for i in 0..inputs.len() {
                // Non-finite first frames, then every seventh sample of every input.
                x[i] = if k < 3 || k % 7 == i { [f64::NAN, f64::INFINITY, f64::NEG_INFINITY][k % 3] } else { inputs[i][k] };
            }
            let mut o = [0.0];
            f.step(&x, &mut o).unwrap();
            assert!(o[0].is_finite(), "{name}: frame {k} gave {}", o[0]);
        }
        assert!(f.nonfinite_count() >= 3 * inputs.len() as u64);
    }
}

#[test]
fn every_kind_is_causal() {
    // Changing the inputs after frame k changes no output up to k, by block
    // and by step.
    for (name, design, inputs) in vectors() {
        let n = inputs[0].len().min(200);
        let k0 = n / 2;
        let mut altered = inputs.clone();
        for x in &mut altered {
            for v in &mut x[k0 + 1..n] {
                *v = -3.0 * *v + 7.0;
            }
        }
        let run = |ins: &Vec<Vec<f64>>| {
            let mut f = Filter::from_json(&design, 1).unwrap();
            let sl: Vec<&[f64]> = ins.iter().map(|x| &x[..n]).collect();
            let mut out = vec![0.0; n];
            f.process(&sl, &mut out).unwrap();
            out
        };
        let (a, b) = (run(&inputs), run(&altered));
        assert_eq!(&a[..=k0], &b[..=k0], "{name}");
        assert_ne!(&a[k0 + 1..], &b[k0 + 1..], "{name}: the alteration must show after k0");
    }
}

#[test]
fn misaligned_double_pointers_are_a_status_not_undefined_behaviour() {
    // A double* one byte off: debug builds used to abort on the slice, release
    // builds read it (undefined behaviour). Now DC_MISALIGNED, nothing written.
    let f = new(MCF, 1);
    let mut raw = [0u8; 64];
    let base = raw.as_mut_ptr();
    let off = (base as usize) % 8;
    let aligned = unsafe { base.add((8 - off) % 8) };
    let bad = unsafe { aligned.add(1) } as *mut f64;
    let good = aligned as *mut f64;
    let x = [1.0, 0.5];
    let mut o = [7.0];
    unsafe {
        assert_eq!(dc_filter_step(f, bad as *const f64, 2, o.as_mut_ptr(), 1), DcStatus::Misaligned);
        assert_eq!(dc_filter_step(f, x.as_ptr(), 2, bad, 1), DcStatus::Misaligned);
        assert_eq!(o, [7.0]);
        let sig = [bad as *const f64, x.as_ptr()];
        assert_eq!(dc_filter_process(f, sig.as_ptr(), 2, 1, o.as_mut_ptr()), DcStatus::Misaligned);
        let sig = [x.as_ptr(), x[1..].as_ptr()];
        assert_eq!(dc_filter_process(f, sig.as_ptr(), 2, 1, bad), DcStatus::Misaligned);
        assert_eq!(dc_filter_process(f, sig.as_ptr(), 2, 1, good), DcStatus::Ok);
        let mut needed = 0usize;
        assert_eq!(dc_filter_coefficients(f, 0, bad, 8, &mut needed), DcStatus::Misaligned);
        assert_eq!(dc_filter_coefficients(f, 0, good, 8, &mut needed), DcStatus::Ok);
        assert_eq!(CStr::from_ptr(dc_status_str(DcStatus::Misaligned as i32)).to_str().unwrap(), "a double buffer is not aligned for double");
        dc_filter_free(f);
    }
}

#[test]
fn implausible_samples_are_rejected_held_and_counted() {
    // |x| > max_abs is held like a NaN; max_abs is a design key.
    let mut f = Filter::from_json(r#"{"kind":"delay_line","frames":0}"#, 1).unwrap();
    assert_eq!(f.max_abs(), 1e9);
    let x = [1.0, 2e9, -1e9, f64::MAX, f64::NAN, 3.0];
    let mut out = [0.0; 6];
    f.process(&[&x], &mut out).unwrap();
    assert_eq!(out, [1.0, 1.0, -1e9, -1e9, -1e9, 3.0]);
    assert_eq!((f.rejected_count(), f.nonfinite_count()), (2, 1));
    let mut g = Filter::from_json(r#"{"kind":"delay_line","frames":0,"max_abs":10}"#, 1).unwrap();
    g.process(&[&[5.0, 11.0, -10.0]], &mut out[..3]).unwrap();
    assert_eq!(&out[..3], &[5.0, 5.0, -10.0]);
    assert!(Filter::from_json(r#"{"kind":"delay_line","frames":0,"max_abs":0}"#, 1).unwrap_err().to_string().contains("'max_abs'"));
    let h = new(r#"{"kind":"delay_line","frames":0,"max_abs":1}"#, 1);
    let mut o = [0.0];
    unsafe {
        assert_eq!(dc_filter_step(h, [5.0].as_ptr(), 1, o.as_mut_ptr(), 1), DcStatus::Ok);
        assert_eq!(dc_filter_rejected_count(h), 1);
        assert_eq!(dc_filter_nonfinite_count(h), 0);
        dc_filter_free(h);
    }
}

#[test]
fn duplicate_keys_are_refused_and_bulky_unused_keys_are_not_kept() {
    let e = Filter::from_json(r#"{"kind":"delay_line","frames":1,"frames":500}"#, 1).unwrap_err().to_string();
    assert!(e.contains("duplicate key \"frames\""), "{e}");
    // A 4 MB unused key is dropped from the handle; small design information stays.
    let big = format!(r#"{{"kind":"mcfarland","b":[0.1],"delay_s":0.2,"w_m":[{}]}}"#, vec!["1.5"; 1 << 20].join(","));
    let f = Filter::from_json(&big, 1).unwrap();
    let j = f.to_json();
    assert!(j.len() < 200 && j.contains("delay_s") && !j.contains("w_m"), "{j}");
    let inner = format!(r#"{{"kind":"spike_reduction","inner":{{"kind":"mcfarland","b":[0.1],"junk":"{}"}}}}"#, "x".repeat(5000));
    assert!(!Filter::from_json(&inner, 1).unwrap().to_json().contains("junk"));
    // A kind this list does not know keeps everything (others add kinds).
    let mut v: serde_json::Value = serde_json::from_str(&big).unwrap();
    v["kind"] = "some_future_kind".into();
    let before = v.clone();
    delaycomp::spec::drop_bulky_unused_keys(&mut v);
    assert_eq!(v, before);
}
