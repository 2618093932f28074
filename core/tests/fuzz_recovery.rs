//! The short recovery fuzz of every runtime kind, run by `cargo test` (and so
//! by `make test`): a few trials per kind and adversarial class, with the
//! bounds of `fuzz/engine.rs` as assertions; and a proptest property over
//! arbitrary f64 bit patterns. The long campaign is `make fuzz`
//! (`examples/fuzz.rs`, >= 10^7 samples per kind).
#![allow(unsafe_code, clippy::neg_cmp_op_on_partial_ord)]

#[path = "../fuzz/engine.rs"]
mod engine;

use delaycomp::Filter;
use engine::{campaign, kinds, Class};
use proptest::prelude::*;

#[test]
fn every_kind_recovers_within_its_bound() {
    // Debug builds are ~20x slower than release: a few trials per class.
    let mut checked = 0;
    for (i, kind) in kinds().iter().enumerate() {
        for (class, history, t) in campaign(kind, 20_000, 2, 1 + i as u64) {
            let what = format!("{} / {} / history {history}", kind.label, class.name());
            assert_eq!(t.panics + t.bad_status, 0, "{what}: panic or bad status");
            assert_eq!(t.nonfinite_outputs, 0, "{what}: non-finite output");
            assert_eq!(t.beyond_bound, 0, "{what}: recovered in {} frames (bound {:?}), {} unrecovered", t.worst_recover, kind.bound(class, history), t.unrecovered);
            checked += 1;
        }
    }
    assert!(checked >= 20 * 6, "{checked}");
}

#[test]
fn the_harness_sees_a_filter_that_does_not_recover() {
    // Plant a fault: a lead/lag whose pole is 0.999 forgets far slower than
    // the bound computed for the shipped design; the tally must say so.
    let mut kind = kinds().into_iter().find(|k| k.label == "leadlag").unwrap();
    kind.design = r#"{"kind":"leadlag","b":[2.0,-1.999],"a":[1.0,-0.999]}"#.into();
    let t = campaign(&kind, 0, 1, 5);
    assert!(t.iter().any(|(_, _, t)| t.beyond_bound > 0));
}

fn special() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(f64::MAX),
        Just(-f64::MAX),
        Just(8.7e307),
        Just(1e300),
        Just(1e160),
        Just(f64::MIN_POSITIVE / 3.0),
        Just(0.0),
        Just(-0.0),
        -1e9..1e9f64,
        -10.0..10.0f64,
        proptest::num::f64::ANY,
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, .. ProptestConfig::default() })]

    /// Any frames (including arbitrary bit patterns), then normal input: no
    /// output is ever non-finite, and once the tail runs every kind with a
    /// bound meets a fresh filter within it.
    #[test]
    fn arbitrary_frames_then_normal_input(adv in proptest::collection::vec(proptest::collection::vec(special(), 5), 1..60), seed in 0u64..1000) {
        let mut rng = engine::Rng(seed);
        for kind in kinds() {
            let mut f = Filter::from_json(&kind.design, 1).unwrap();
            let ni = f.inputs().len();
            // Frames here hold 4 values and one output: the pose kinds (7 or
            // 10 inputs, 7 outputs) and banks (several channels) are the
            // campaign's and the short run's above.
            if ni > 4 || f.n_outputs() != 1 || f.channels() != 1 {
                continue;
            }
            let tail = engine::Normal::new(&mut rng);
            let class = if adv.iter().all(|fr| fr[..ni].iter().any(|v| !(v.abs() <= 1e9))) { Class::NonFinite } else { Class::Garbage };
            // Kinds with long bounds are the campaign's (this runs in debug builds).
            let Some(bound) = kind.bound(class, false).filter(|b| *b <= 400) else { continue };
            let mut fresh = Filter::from_json(&kind.design, 1).unwrap();
            let mut o = [0.0];
            for fr in &adv {
                f.step(&fr[..ni], &mut o).unwrap();
                prop_assert!(o[0].is_finite(), "{}: non-finite output {} on adversarial input", kind.label, o[0]);
            }
            let mut x = [0.0; 5];
            let mut last_bad = None;
            for k in 0..bound + 50 {
                tail.frame(k, ni, &mut x);
                let mut w = [0.0];
                f.step(&x[..ni], &mut o).unwrap();
                fresh.step(&x[..ni], &mut w).unwrap();
                prop_assert!(o[0].is_finite(), "{}: non-finite output after resume", kind.label);
                if !((o[0] - w[0]).abs() <= engine::TOL * w[0].abs().max(tail.scale)) {
                    last_bad = Some(k);
                }
            }
            prop_assert!(last_bad.is_none_or(|k| k < bound), "{}: differs from a fresh filter at tail frame {:?} (bound {bound})", kind.label, last_bad);
        }
    }
}
