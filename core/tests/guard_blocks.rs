//! `Filter::process` guards its input per block of frames (256) and runs the
//! kind's block form on clean blocks, stepping the others: over a record of
//! many such blocks, with non-finite and implausible samples in some of them
//! (first, middle and last frames of a block), it equals stepping frame by
//! frame bit for bit, for every kind of the shared test vectors, and counts
//! the same replaced samples.


use delaycomp::Filter;

mod common;
use common::vectors;


#[test]
fn guarded_blocks_of_a_long_record_equal_steps_bit_for_bit() {
    for (name, design, clean) in vectors() {
        // Four copies of the vector's record: 2400 frames, ten guard blocks.
        let mut inputs: Vec<Vec<f64>> = clean.iter().map(|x| x.repeat(4)).collect();
        let n = inputs[0].len();
        let last = inputs.len() - 1;
        // A NaN on a block's first frame, an infinity on another's last, a
        // finite value beyond max_abs (1e9) mid-block, max_abs itself (kept)
        // and the float just above it (replaced) in other blocks, and large
        // but accepted values (the sum test fails, the exact test passes) in
        // one block.
        let above = f64::from_bits(1e9f64.to_bits() + 1);
        for (i, k, v) in [(0, 256, f64::NAN), (last, 767, f64::INFINITY), (0, 1100, 5e9), (last, 1101, -1e300), (0, 1900, 1e9), (last, 2100, -above)] {
            inputs[i][k] = v;
        }
        for k in 1536..1600 {
            inputs[0][k] = 9e8 * if k % 2 == 0 { 1.0 } else { -1.0 };
        }
        let mut blocks = Filter::from_json(&design, 1).unwrap();
        let mut steps = Filter::from_json(&design, 1).unwrap();
        let sl: Vec<&[f64]> = inputs.iter().map(|x| x.as_slice()).collect();
        let mut got = vec![0.0; n];
        blocks.process(&sl, &mut got).unwrap();
        let mut x = vec![0.0; inputs.len()];
        for k in 0..n {
            for i in 0..inputs.len() {
                x[i] = inputs[i][k];
            }
            let mut o = [0.0];
            steps.step(&x, &mut o).unwrap();
            assert!(got[k].to_bits() == o[0].to_bits(), "{name}: frame {k}: block {} vs step {}", got[k], o[0]);
        }
        // (mcfarland_nonfinite carries NaNs of its own.)
        assert!(blocks.nonfinite_count() >= 2 && blocks.rejected_count() == 3, "{name}");
        assert_eq!((blocks.nonfinite_count(), blocks.rejected_count()), (steps.nonfinite_count(), steps.rejected_count()), "{name}");
        assert_eq!(blocks.spike_count(), steps.spike_count(), "{name}");
    }
}
