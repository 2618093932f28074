//! The shared test vectors of `testdata/vectors/` (written by
//! `tools/make_vectors.py` from independent numpy/scipy references) run
//! through the Rust API; Python and C run the same files.

use std::fs;
use std::path::PathBuf;

use delaycomp::Filter;

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../testdata/vectors")
}

fn load(name: &str) -> (String, Vec<Vec<f64>>, Vec<f64>) {
    let design = fs::read_to_string(dir().join(format!("{name}.json"))).unwrap();
    let csv = fs::read_to_string(dir().join(format!("{name}.csv"))).unwrap();
    let mut rows = csv.lines().filter(|l| !l.starts_with('#'));
    let header: Vec<&str> = rows.next().unwrap().split(',').collect();
    let ni = header.len() - 1;
    let mut inputs = vec![Vec::new(); ni];
    let mut expected = Vec::new();
    for line in rows {
        let vals: Vec<f64> = line.split(',').map(|v| v.parse::<f64>().unwrap()).collect();
        for i in 0..ni {
            inputs[i].push(vals[i]);
        }
        expected.push(vals[ni]);
    }
    (design, inputs, expected)
}

#[test]
fn every_vector_matches_step_and_process() {
    let index = fs::read_to_string(dir().join("INDEX")).unwrap();
    let names: Vec<&str> = index.lines().filter(|l| !l.is_empty()).collect();
    assert!(names.len() >= 9);
    for name in names {
        let (design, inputs, expected) = load(name);
        // Batch.
        let mut f = Filter::from_json(&design, 1).unwrap();
        let slices: Vec<&[f64]> = inputs.iter().map(|v| v.as_slice()).collect();
        let mut out = vec![0.0; expected.len()];
        f.process(&slices, &mut out).unwrap();
        // Per sample, after a reset.
        f.reset();
        let mut x = vec![0.0; inputs.len()];
        for k in 0..expected.len() {
            for i in 0..inputs.len() {
                x[i] = inputs[i][k];
            }
            let mut o = [0.0];
            f.step(&x, &mut o).unwrap();
            assert!((o[0] - out[k]).abs() <= 1e-12, "{name}: step and process differ at {k}");
            assert!(o[0].is_finite(), "{name}: non-finite output at {k}");
            assert!(
                (o[0] - expected[k]).abs() <= 1e-12 * (1.0 + expected[k].abs()),
                "{name}: frame {k}: core {} vs reference {}",
                o[0],
                expected[k]
            );
        }
    }
}

#[test]
fn json_round_trip_gives_the_same_filter() {
    let (design, inputs, expected) = load("mcfarland_sr_200ms");
    let f = Filter::from_json(&design, 1).unwrap();
    let mut g = Filter::from_json(&f.to_json(), 1).unwrap();
    let slices: Vec<&[f64]> = inputs.iter().map(|v| v.as_slice()).collect();
    let mut out = vec![0.0; expected.len()];
    g.process(&slices, &mut out).unwrap();
    for (a, b) in out.iter().zip(&expected) {
        assert!((a - b).abs() <= 1e-12);
    }
}
