//! The piloted loop's per-frame path (`src/piloted_loop.rs`) does not allocate:
//! a whole run of `PilotedLoop::step` with every compensator form (none, a
//! (y, y') filter, a (y, y', y'', u) filter), a remnant, a regulator and an
//! asynchronous visual delay, under a counting allocator.
#![allow(unsafe_code)]

use delaycomp::piloted_loop::{Observer, PilotStage, PilotedLoop, VisualDelay};
use delaycomp::Filter;

mod common;
use common::allocs;

#[global_allocator]
static A: common::Counting = common::Counting;

#[test]
fn a_run_of_frames_does_not_allocate() {
    let before = allocs();
    std::hint::black_box(vec![1.0f64; 10]);
    assert_eq!(allocs() - before, 1, "the counter sees allocations");
    let n = 3000;
    let noise: Vec<f64> = (0..n).map(|k| (0.7 * k as f64).sin()).collect();
    let cmd: Vec<f64> = (0..n).map(|k| 0.05 * (0.01 * k as f64).sin()).collect();
    let designs: [Option<&str>; 3] = [
        None,
        Some(r#"{"kind": "mcfarland", "b": [2.9979, -5.5197, 2.7219]}"#),
        Some(r#"{"kind": "state_space_coeff", "c": [1.0, 0.1, 0.005, 0.0001, 0.0001], "frame_s": 0.016666666666666666, "integral_y_weight": -0.15, "integral_u_weight": 1.0}"#),
    ];
    for design in designs {
        let mut filter = design.map(|d| Filter::from_json(d, 1).unwrap());
        let inputs: Option<Vec<usize>> = filter.as_ref().map(|f| (0..f.inputs().len()).collect());
        let pilot = PilotStage::new(&[0.0, 0.02, 0.019], &[-1.8, 0.81], 1.0, 12, 0.3, 0.1, 0.003, &noise).unwrap();
        let reg = PilotStage::new(&[0.5, -0.45], &[-0.9], 1.0, 3, 0.0, 0.0, 0.0, &[]).unwrap();
        let mut lp = PilotedLoop::new(
            Observer::new(true, true, true, 1.0 / 240.0).unwrap(),
            inputs.as_deref(),
            VisualDelay::new(12, &[0.0, 0.5, 0.25]).unwrap(),
            pilot,
            Some(reg),
            &cmd,
            0.05,
            0.01,
            -0.2,
        )
        .unwrap();
        let mut sum = 0.0;
        let before = allocs();
        for k in 0..n {
            let x = k as f64 * 0.01;
            let raw = [0.1 * x.sin(), 0.05, 0.2 * x.cos(), 0.01, -0.02, 0.3 * x.sin(), 0.1, 0.0];
            let (a, e) = lp.step(&raw, filter.as_mut()).unwrap();
            sum += a + e;
        }
        assert_eq!(allocs() - before, 0, "{design:?}: allocation in the per-frame path");
        assert!(sum.is_finite());
        assert!(lp.logs().u.iter().any(|&u| u != 0.0));
    }
}
