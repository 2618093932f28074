//! The gain-scheduled predictor (`state_space_scheduled`, `src/scheduled.rs`)
//! through the multi-channel `Filter`: no allocation per frame, non-finite
//! input (the scheduling variable included) held and recovered from exactly,
//! equality with `state_space_coeff` at a breakpoint, and causality.
#![allow(unsafe_code)]

use delaycomp::Filter;

mod common;
use common::allocs;

#[global_allocator]
static A: common::Counting = common::Counting;

const DESIGN: &str = r#"{"kind":"state_space_scheduled","schedule":[20,60,120],
 "c":[[0.98,0.19,0.013,0.010,0.033],[0.97,0.20,0.015,0.006,0.020],[0.99,0.18,0.011,0.004,0.010]],
 "integral_u_weight":[1.0,1.5,2.0],"integral_y_weight":[-0.1,-0.2,-0.3],"frame_s":0.0166666666666666667}"#;

fn frame(k: usize) -> [f64; 5] {
    let t = k as f64 / 60.0;
    [t.sin(), t.cos(), -t.sin(), 0.3 * (2.1 * t).sin(), 70.0 + 60.0 * (0.05 * t).sin()]
}

#[test]
fn no_allocation_per_frame() {
    let mut f = Filter::from_json(DESIGN, 2).unwrap();
    assert_eq!(f.inputs(), &["y", "dy", "ddy", "u", "s"]);
    let n = 3000;
    let sig: Vec<Vec<f64>> = (0..5).map(|i| (0..n * 2).map(|k| frame(k / 2)[i]).collect()).collect();
    let refs: Vec<&[f64]> = sig.iter().map(|s| s.as_slice()).collect();
    let mut out = vec![0.0; n * 2];
    let mut x = [0.0; 10];
    let mut o = [0.0; 2];
    let before = allocs();
    f.process(&refs, &mut out).unwrap();
    for k in 0..n {
        let fr = frame(k);
        x[..5].copy_from_slice(&fr);
        x[5..].copy_from_slice(&fr);
        f.step(&x, &mut o).unwrap();
    }
    assert_eq!(allocs() - before, 0);
    assert!(out.iter().all(|v| v.is_finite()));
}

#[test]
fn nonfinite_input_is_held_and_the_tail_equals_a_fresh_filter() {
    for bad_input in 0..5 {
        let mut f = Filter::from_json(DESIGN, 1).unwrap();
        let mut o = [0.0];
        for k in 0..500 {
            f.step(&frame(k), &mut o).unwrap();
        }
        for (j, bad) in [f64::NAN, f64::INFINITY, -f64::INFINITY, 1e300].into_iter().enumerate() {
            let mut x = frame(500 + j);
            x[bad_input] = bad;
            f.step(&x, &mut o).unwrap();
            assert!(o[0].is_finite(), "input {bad_input}: {bad} gave {}", o[0]);
        }
        let mut fresh = Filter::from_json(DESIGN, 1).unwrap();
        let mut w = [0.0];
        for k in 600..900 {
            f.step(&frame(k), &mut o).unwrap();
            fresh.step(&frame(k), &mut w).unwrap();
            assert_eq!(o[0], w[0], "input {bad_input}, frame {k}");
        }
        assert_eq!(f.nonfinite_count(), 3);
        assert_eq!(f.rejected_count(), 1);
    }
}

#[test]
fn at_a_breakpoint_it_equals_the_fixed_kind() {
    let fixed = r#"{"kind":"state_space_coeff","c":[0.97,0.20,0.015,0.006,0.020],"integral_u_weight":1.5,
        "integral_y_weight":-0.2,"frame_s":0.0166666666666666667}"#;
    let mut a = Filter::from_json(DESIGN, 1).unwrap();
    let mut b = Filter::from_json(fixed, 1).unwrap();
    let (mut oa, mut ob) = ([0.0], [0.0]);
    for k in 0..2000 {
        let mut x = frame(k);
        x[4] = 60.0;
        a.step(&x, &mut oa).unwrap();
        b.step(&x[..4], &mut ob).unwrap();
        assert_eq!(oa[0], ob[0], "frame {k}");
    }
    assert_eq!(a.coefficients(0).unwrap(), &[0.97, 0.20, 0.015, 0.006, 0.020]);
}

#[test]
fn causal_output_at_k_ignores_later_frames() {
    let n = 400;
    let mut a = Filter::from_json(DESIGN, 1).unwrap();
    let mut b = Filter::from_json(DESIGN, 1).unwrap();
    let (mut oa, mut ob) = ([0.0], [0.0]);
    for k in 0..n {
        let x = frame(k);
        let mut z = x;
        if k > 250 {
            // a different future on every input, the scheduling variable included
            for (i, v) in z.iter_mut().enumerate() {
                *v += 5.0 * (i as f64 + 1.0);
            }
        }
        a.step(&x, &mut oa).unwrap();
        b.step(&z, &mut ob).unwrap();
        if k <= 250 {
            assert_eq!(oa[0], ob[0], "frame {k}");
        } else {
            assert_ne!(oa[0], ob[0], "frame {k}");
        }
    }
}

#[test]
fn bad_designs_name_the_key() {
    let e = |t: &str| Filter::from_json(t, 1).unwrap_err().to_string();
    assert!(e(r#"{"kind":"state_space_scheduled","c":[[1,0,0,0,0],[1,0,0,0,0]],"frame_s":0.1}"#).contains("'schedule'"));
    assert!(e(r#"{"kind":"state_space_scheduled","schedule":[2,1],"c":[[1,0,0,0,0],[1,0,0,0,0]],"frame_s":0.1}"#).contains("'schedule'"));
    assert!(e(r#"{"kind":"state_space_scheduled","schedule":[1,2],"c":[[1,0,0,0,0]],"frame_s":0.1}"#).contains("'c'"));
    assert!(e(r#"{"kind":"state_space_scheduled","schedule":[1,2],"c":[[1,0,0,0,0],[1,0,0,0,0]]}"#).contains("'frame_s'"));
    assert!(e(r#"{"kind":"state_space_scheduled","schedule":[1,2],"c":[[1,0,0,0,0],[1,0,0,0,0]],"frame_s":0.1,"integral_u_weight":[1]}"#)
        .contains("'integral_u_weight'"));
    // one number stands for every breakpoint
    assert!(Filter::from_json(r#"{"kind":"state_space_scheduled","schedule":[1,2],"c":[[1,0,0,0,0],[1,0,0,0,0]],"frame_s":0.1,"integral_u_weight":2}"#, 1).is_ok());
}
