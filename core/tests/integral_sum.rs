//! The state-space integral's three-level sum (`statespace::Integral`): its
//! stated rounding bound against an exactly rounded sum (Shewchuk's
//! partials, the algorithm of Python's `math.fsum`), and `Filter::process`
//! equal to `Filter::step` bit for bit on random records with bad samples,
//! random call lengths, with and without the leak.

use delaycomp::statespace::{Integral, INTEGRAL_BLOCK};
use delaycomp::Filter;

mod common;
use common::Rng;

/// A running exact sum: non-overlapping partials whose sum is exactly the
/// sum of everything added (Shewchuk 1997, the two-sum of Knuth/Dekker).
struct ExactSum(Vec<f64>);

impl ExactSum {
    fn add(&mut self, mut x: f64) {
        let mut i = 0;
        for j in 0..self.0.len() {
            let mut y = self.0[j];
            if x.abs() < y.abs() {
                std::mem::swap(&mut x, &mut y);
            }
            let hi = x + y;
            let lo = y - (hi - x);
            if lo != 0.0 {
                self.0[i] = lo;
                i += 1;
            }
            x = hi;
        }
        self.0.truncate(i);
        self.0.push(x);
    }

    /// The sum, within one rounding of the exact value (the partials are
    /// non-overlapping, added from the largest).
    fn value(&self) -> f64 {
        self.0.iter().rev().fold(0.0, |acc, &p| acc + p)
    }
}

/// Checks the docstring's bound at every frame of one record; returns the
/// largest error in units of (|init| + sum |d|) * 2^-53, for the three-level
/// sum and for the plain recursion on the same increments.
fn check_bound(frame_s: f64, w_u: f64, w_y: f64, init: f64, y: &[f64], u: &[f64]) -> (f64, f64) {
    let mut it = Integral::new(frame_s, w_u, w_y, init).unwrap();
    let unit = 2f64.powi(-53);
    let mut exact = ExactSum(vec![]);
    exact.add(init);
    let mut abs_total = init.abs();
    let mut serial = init;
    let (mut worst, mut worst_serial) = (0.0f64, 0.0f64);
    let mut g_prev = 0.0;
    for k in 0..y.len() {
        let got = it.step(y[k], u[k]);
        // The increment as the core computes it (the same operations).
        let g = if w_y == 0.0 { w_u * u[k] } else { w_u * u[k] + w_y * y[k] };
        if k > 0 {
            let d = 0.5 * frame_s * (g + g_prev);
            exact.add(d);
            abs_total += d.abs();
            serial += d;
        }
        g_prev = g;
        // 2 additions in the chunk's scan, 7 in the carry, 1 into the
        // block's sum, one per block into the base.
        let h = (10 + k.div_ceil(INTEGRAL_BLOCK)) as f64;
        let gamma = h * unit / (1.0 - h * unit);
        let want = exact.value();
        // One rounding of the reference on top of the bound.
        let err = (got - want).abs();
        assert!(err <= gamma * abs_total + want.abs() * unit, "frame {k}: error {err:e} above the bound {:e}", gamma * abs_total);
        if abs_total > 0.0 {
            worst = worst.max(err / (abs_total * unit));
            worst_serial = worst_serial.max((serial - want).abs() / (abs_total * unit));
        }
    }
    (worst, worst_serial)
}

#[test]
fn the_integral_is_within_its_stated_rounding_bound_of_the_exact_sum() {
    let mut rng = Rng(11);
    let n = 100_000;
    // A random walk of u (a pilot's stick), a y with a bias, mixed weights.
    let mut u = vec![0.0; n];
    let mut y = vec![0.0; n];
    for k in 1..n {
        u[k] = u[k - 1] + (rng.unit() - 0.5) * 0.1;
        y[k] = 0.3 + (k as f64 * 0.001).sin() + 1e-3 * (rng.unit() - 0.5);
    }
    let (worst, worst_serial) = check_bound(1.0 / 60.0, 0.7, -0.3, 0.25, &y, &u);
    println!("random walk: three-level {worst:.1} u, plain recursion {worst_serial:.1} u (of |init| + sum |d|)");
    // Constant increments of 0.1 / 60 (not representable): every add of the
    // plain recursion rounds the same way, its error grows with k.
    let ones = vec![0.1; n];
    let (worst, worst_serial) = check_bound(1.0 / 60.0, 1.0, 0.0, 0.0, &y, &ones);
    println!("constant: three-level {worst:.1} u, plain recursion {worst_serial:.1} u");
    assert!(worst < worst_serial, "the three-level sum should beat the recursion on constant increments");
    // Alternating signs and magnitudes over 12 decades.
    let wild: Vec<f64> = (0..20_000).map(|k| if k % 2 == 0 { 1.0 } else { -1.0 } * 10f64.powi(rng.below(13) as i32 - 6) * rng.unit()).collect();
    check_bound(0.02, 1.0, 0.0, -3.0, &y[..20_000], &wild);
}

#[test]
fn process_equals_step_bit_for_bit_on_random_records_with_bad_samples() {
    let mut rng = Rng(5);
    for trial in 0..12 {
        let leak = if trial % 2 == 1 { r#","integral_leak_s":1.5"# } else { "" };
        let design = format!(
            r#"{{"kind":"state_space_coeff","c":[0.979,0.19,0.0127,0.0103,0.033],"frame_s":0.0166666666666666667,"integral_u_weight":{},"integral_y_weight":{},"integral_init":{}{leak},"max_abs":1e6}}"#,
            rng.unit() + 0.5,
            rng.unit() - 0.5,
            rng.unit()
        );
        let n = 3000 + rng.below(3000);
        let mut sig: Vec<Vec<f64>> = (0..4).map(|_| (0..n).map(|k| (k as f64 * 0.01 * (1.0 + rng.unit())).sin() + 0.1 * rng.unit()).collect()).collect();
        for _ in 0..rng.below(12) {
            let bad = [f64::NAN, f64::INFINITY, -f64::INFINITY, 3e6, -1e300][rng.below(5)];
            let (i, k) = (rng.below(4), rng.below(n));
            sig[i][k] = bad;
        }
        let mut blocks = Filter::from_json(&design, 1).unwrap();
        let mut steps = Filter::from_json(&design, 1).unwrap();
        let mut got = vec![0.0; n];
        let mut k0 = 0;
        while k0 < n {
            let span = [3, 100, 700, 3000][rng.below(4)];
            let k1 = (k0 + 1 + rng.below(span)).min(n);
            let sl: Vec<&[f64]> = sig.iter().map(|s| &s[k0..k1]).collect();
            blocks.process(&sl, &mut got[k0..k1]).unwrap();
            k0 = k1;
        }
        for k in 0..n {
            let mut o = [0.0];
            steps.step(&[sig[0][k], sig[1][k], sig[2][k], sig[3][k]], &mut o).unwrap();
            assert_eq!(got[k].to_bits(), o[0].to_bits(), "trial {trial}, frame {k}");
            assert!(got[k].is_finite());
        }
        assert_eq!(blocks.nonfinite_count(), steps.nonfinite_count());
        assert_eq!(blocks.rejected_count(), steps.rejected_count());
    }
}
