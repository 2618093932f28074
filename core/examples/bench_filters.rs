//! Cost of the fixed runtime filters through the Rust API against a floor: the
//! same arithmetic as a tight loop written here, with no `Filter` around it
//! (no input guard, no hold, no kind dispatch, no block splitting).
//!
//! ```text
//! cargo run --release --example bench_filters -- [--samples N] [--rounds R] [--quick] [--json] [--only SUBSTRING]
//! ```
//!
//! Goals (issue 13, point 2): every fixed filter <= 2x its floor, and the
//! state-space coefficient form <= McFarland's cost per sample (both through
//! `Filter::process`). Each filter runs at two record lengths: `--samples`
//! (default 10^6, the inputs far larger than the caches: memory-bound) and
//! 4096 samples called 16 times per run (in cache: the arithmetic and the
//! per-call overhead show). A timing is the fastest of 5 back-to-back runs
//! (a run preempted by another process drops out). Every round times every
//! floor and filter once, in alternating order (interleaved rounds), so a
//! load change hits both; the ratio is taken per round and printed as min
//! and median. Before timing, each
//! floor's output is checked against the filter's (the floor really is the
//! same arithmetic). The load average (`/proc/loadavg`) is printed before and
//! after. `--quick` (3 rounds, 2*10^5 samples) never prints a verdict.
//! Last, the memory traffic alone at `--samples`: sums of 2 and of 4 input
//! streams into one output (McFarland reads two, state_space_coeff four),
//! the least any kernel reading those streams can cost there, and the
//! 4-stream figure against McFarland's cost (above 1, the goal cannot be met
//! at that length by any kernel reading state_space_coeff's inputs).

use std::hint::black_box;
use std::time::Instant;

use delaycomp::Filter;

// SplitMix64, for reproducible signals without a dependency (the tests' one).
#[path = "../tests/common/rng.rs"]
#[allow(dead_code)]
mod rng;
use rng::Rng;

/// A floor kernel: reads the inputs, writes one output per sample.
type Floor = Box<dyn FnMut(&[&[f64]], &mut [f64])>;

struct Case {
    name: &'static str,
    design: String,
    /// Indices into the signal set [y, dy, ddy, u].
    inputs: &'static [usize],
    floor: Floor,
}

/// A pilot-like attitude record at 60 Hz: y, its rate, acceleration and a
/// control, with a little measurement noise.
fn signals(n: usize) -> [Vec<f64>; 4] {
    let mut rng = Rng(20071201);
    let t = 1.0 / 60.0;
    let mut s: [Vec<f64>; 4] = Default::default();
    for k in 0..n {
        let x = k as f64 * t;
        let noise = 1e-3 * (rng.unit() - 0.5);
        s[0].push(0.3 * (0.7 * x).sin() + 0.1 * (2.3 * x).sin() + noise);
        s[1].push(0.21 * (0.7 * x).cos() + 0.23 * (2.3 * x).cos() + 10.0 * noise);
        s[2].push(-0.147 * (0.7 * x).sin() - 0.529 * (2.3 * x).sin());
        s[3].push(0.5 * (1.1 * x).sin() + noise);
    }
    s
}

fn iir1(b: [f64; 2], a1: f64) -> Floor {
    Box::new(move |x, out| {
        let x = x[0];
        // Primed at the steady state of x[0], as the filter is.
        let y0 = (b[0] + b[1]) / (1.0 + a1) * x[0];
        let mut z0 = b[1] * x[0] - a1 * y0;
        for (o, &xi) in out.iter_mut().zip(x) {
            let y = b[0] * xi + z0;
            z0 = b[1] * xi - a1 * y;
            *o = y;
        }
    })
}

fn iir2(b: [f64; 3], a: [f64; 3]) -> Floor {
    Box::new(move |x, out| {
        let x = x[0];
        let y0 = (b[0] + b[1] + b[2]) / (a[0] + a[1] + a[2]) * x[0];
        let mut z1 = b[2] * x[0] - a[2] * y0;
        let mut z0 = b[1] * x[0] - a[1] * y0 + z1;
        for (o, &xi) in out.iter_mut().zip(x) {
            let y = b[0] * xi + z0;
            z0 = b[1] * xi - a[1] * y + z1;
            z1 = b[2] * xi - a[2] * y;
            *o = y;
        }
    })
}

/// `y + sum_i b_i v(k - i)`, the history primed with v(0).
fn velocity<const M: usize>(b: [f64; M]) -> Floor {
    Box::new(move |x, out| {
        let (y, v) = (x[0], x[1]);
        let at = |k: usize, i: usize| if k >= i { v[k - i] } else { v[0] };
        for k in 0..(M - 1).min(y.len()) {
            let mut acc = 0.0;
            for i in 0..M {
                acc += b[i] * at(k, i);
            }
            out[k] = y[k] + acc;
        }
        for k in M - 1..y.len() {
            let mut acc = 0.0;
            for i in 0..M {
                acc += b[i] * v[k - i];
            }
            out[k] = y[k] + acc;
        }
    })
}

/// McFarland, then Eqs. (4.1)-(4.2) with md the maximum |dy| over the last
/// `window` frames (a monotonic queue) and the re-anchoring after
/// `max_streak` limited frames: the arithmetic of `spike_reduction` on
/// clean input, in one loop.
fn spike(b: [f64; 3], mu: f64, window: usize, max_streak: usize) -> Floor {
    let cap = window.next_power_of_two();
    let mask = cap - 1;
    let mut queue = vec![(0.0f64, 0u64); cap];
    Box::new(move |x, out| {
        let (y, v) = (x[0], x[1]);
        let (mut v1, mut v2) = (v[0], v[0]);
        let (mut head, mut tail) = (0usize, 0usize);
        let (mut y_prev, mut out_prev, mut md, mut streak) = (0.0, 0.0, 0.0, 0usize);
        for k in 0..y.len() {
            let v0 = v[k];
            let yp = y[k] + (b[0] * v0 + b[1] * v1 + b[2] * v2);
            v2 = v1;
            v1 = v0;
            if k == 0 {
                y_prev = y[0];
                out_prev = yp;
                out[0] = yp;
                continue;
            }
            let dy = (y[k] - y_prev).abs();
            let t = k as u64 + 1;
            while tail > head && queue[(tail - 1) & mask].0 <= dy {
                tail -= 1;
            }
            while tail > head && queue[head & mask].1 + window as u64 <= t {
                head += 1;
            }
            queue[tail & mask] = (dy, t);
            tail += 1;
            md = queue[head & mask].0;
            y_prev = y[k];
            let dp = yp - out_prev;
            let o = if dp != 0.0 && dp.abs() >= mu * md {
                streak += 1;
                if streak > max_streak {
                    streak = 0;
                    yp
                } else {
                    out_prev + dp.signum() * md
                }
            } else {
                streak = 0;
                yp
            };
            out_prev = o;
            out[k] = o;
        }
        black_box(md);
    })
}

/// `c . [y, dy, ddy, u, I]` with the trapezoidal integral of
/// `g = w_u u`, as the core forms them (`statespace::Integral` with the
/// design's default weights 1 and 0, `StateSpaceCoeff::step`): each chunk
/// of `INTEGRAL_CHUNK` increments scanned in two levels, a carry over the
/// chunks of a block of `INTEGRAL_BLOCK`, a base over the blocks, and the
/// output's products fused into its additions. One loop, one frame after
/// the other, compiled for FMA where the CPU has it (else `mul_add` is a
/// library call).
fn state_space_coeff(c: [f64; 5], frame_s: f64) -> Floor {
    Box::new(move |x, out| {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: the function needs FMA, and the CPU has it.
            #[allow(unsafe_code)]
            return unsafe { ssc_floor_fma(&c, frame_s, x, out) };
        }
        ssc_floor(&c, frame_s, x, out)
    })
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "fma")]
fn ssc_floor_fma(c: &[f64; 5], frame_s: f64, x: &[&[f64]], out: &mut [f64]) {
    ssc_floor(c, frame_s, x, out)
}

#[inline(always)]
fn ssc_floor(c: &[f64; 5], frame_s: f64, x: &[&[f64]], out: &mut [f64]) {
    let (p, q) = (delaycomp::statespace::INTEGRAL_BLOCK, delaycomp::statespace::INTEGRAL_CHUNK);
    assert_eq!(q, 4);
    let w_u = 1.0;
    let (y, dy, ddy, u) = (x[0], x[1], x[2], x[3]);
    let h = 0.5 * frame_s;
    let (mut base, mut carry, mut count) = (0.0, -0.0, 0);
    let (mut x0, mut x1, mut x2, mut x10) = (0.0, 0.0, 0.0, 0.0);
    let mut g_prev = w_u * u[0];
    for k in 0..y.len() {
        let g = w_u * u[k];
        let mut integral = base;
        if k > 0 {
            let d = h * (g + g_prev);
            let t = match count % 4 {
                0 => {
                    x0 = d;
                    d
                }
                1 => {
                    x1 = d;
                    x10 = d + x0;
                    x10
                }
                2 => {
                    x2 = d;
                    (d + x1) + x0
                }
                _ => (d + x2) + x10,
            };
            let r = carry + t;
            integral = base + r;
            count += 1;
            if count == p {
                (base, carry, count) = (integral, -0.0, 0);
            } else if count % 4 == 0 {
                carry = r;
            }
        }
        g_prev = g;
        out[k] = c[4].mul_add(integral, c[3].mul_add(u[k], c[2].mul_add(ddy[k], c[1].mul_add(dy[k], c[0] * y[k]))));
    }
}

fn cases() -> Vec<Case> {
    let t = 1.0 / 60.0;
    let mc = [2.779152988988912, -5.095464671704649, 2.516311682715736];
    // A 6-tap velocity form (td-LS picks 2, 3, 4 or 6 taps; fitted values vary).
    let td6 = [1.9, -2.4, 0.3, 0.9, -0.6, 0.1];
    let pade_b = [0.07692307692307693, 0.15384615384615385, 1.0];
    let pade_a = [1.0, 0.15384615384615385, 0.07692307692307693];
    // Tustin lead/lag of the test vectors: b, a of (z + c_n)/(z + c_d).
    let ll = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../testdata/vectors/leadlag_tustin.json")).unwrap();
    let ll: serde_json::Value = serde_json::from_str(&ll).unwrap();
    let f = |k: &str, i: usize| ll[k][i].as_f64().unwrap();
    let (lb, la1) = ([f("b", 0), f("b", 1)], f("a", 1));
    let ssc = [0.9790493272990406, 0.19022797611175854, 0.012707336198646791, 0.010299273007819604, 0.03305917902752889];
    let frac = 2.4f64;
    let (whole, fr) = (frac.floor() as usize, frac - frac.floor());
    vec![
        Case {
            name: "delay_line (5 frames)",
            design: r#"{"kind":"delay_line","frames":5}"#.into(),
            inputs: &[0],
            floor: Box::new(|x, out| {
                let (x, d) = (x[0], 5);
                let head = d.min(x.len());
                out[..head].fill(x[0]);
                out[head..].copy_from_slice(&x[..x.len() - head]);
            }),
        },
        Case {
            name: "fractional_delay (2.4)",
            design: r#"{"kind":"fractional_delay","delay_frames":2.4}"#.into(),
            inputs: &[0],
            floor: Box::new(move |x, out| {
                let x = x[0];
                let (a, b) = (1.0 - fr, fr);
                let at = |k: usize, lag: usize| if k >= lag { x[k - lag] } else { x[0] };
                for k in 0..(whole + 1).min(x.len()) {
                    out[k] = a * at(k, whole) + b * at(k, whole + 1);
                }
                for k in whole + 1..x.len() {
                    out[k] = a * x[k - whole] + b * x[k - whole - 1];
                }
            }),
        },
        Case {
            name: "pade_delay (25 ms, order 2)",
            design: format!(r#"{{"kind":"pade_delay","b":{pade_b:?},"a":{pade_a:?}}}"#),
            inputs: &[0],
            floor: iir2(pade_b, pade_a),
        },
        Case {
            name: "leadlag (Tustin, order 1)",
            design: format!(r#"{{"kind":"leadlag","b":{lb:?},"a":[1.0,{la1:?}]}}"#),
            inputs: &[0],
            floor: iir1(lb, la1),
        },
        Case {
            name: "extrapolator (200 ms)",
            design: r#"{"kind":"extrapolator","delay_s":0.2}"#.into(),
            inputs: &[0, 1],
            floor: velocity([0.2]),
        },
        Case {
            name: "mcfarland (3 taps)",
            design: format!(r#"{{"kind":"mcfarland","b":{mc:?}}}"#),
            inputs: &[0, 1],
            floor: velocity(mc),
        },
        Case {
            name: "td-ls velocity form (6 taps)",
            design: format!(r#"{{"kind":"mcfarland","b":{td6:?}}}"#),
            inputs: &[0, 1],
            floor: velocity(td6),
        },
        Case {
            name: "mcfarland + spike reduction",
            design: format!(r#"{{"kind":"spike_reduction","mu":2.5,"inner":{{"kind":"mcfarland","b":{mc:?}}}}}"#),
            inputs: &[0, 1],
            floor: spike(mc, 2.5, delaycomp::spike::DEFAULT_MD_WINDOW_FRAMES, delaycomp::spike::DEFAULT_MAX_LIMITED_FRAMES),
        },
        Case {
            name: "state_space_coeff (model II)",
            design: format!(r#"{{"kind":"state_space_coeff","c":{ssc:?},"frame_s":{t:?}}}"#),
            inputs: &[0, 1, 2, 3],
            floor: state_space_coeff(ssc, t),
        },
    ]
}

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg").map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" ")).unwrap_or_else(|_| "unknown".into())
}

fn min_median(v: &[f64]) -> (f64, f64) {
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    let m = s.len();
    let med = if m % 2 == 1 { s[m / 2] } else { 0.5 * (s[m / 2 - 1] + s[m / 2]) };
    (s[0], med)
}

/// One size: per case, per round, ns/sample of the floor and of the filter.
struct Timings {
    floor: Vec<Vec<f64>>,
    core: Vec<Vec<f64>>,
}

/// Runs per timing, of which the fastest counts.
const REPS: usize = 5;

fn run_size(cases: &mut [Case], n: usize, calls: usize, rounds: usize) -> Timings {
    let sig = signals(n);
    let mut filters: Vec<Filter> = cases.iter().map(|c| Filter::from_json(&c.design, 1).unwrap()).collect();
    let mut out_f = vec![0.0; n];
    let mut out_c = vec![0.0; n];
    // The floors compute what the filters do.
    for (c, f) in cases.iter_mut().zip(filters.iter_mut()) {
        let ins: Vec<&[f64]> = c.inputs.iter().map(|&i| sig[i].as_slice()).collect();
        (c.floor)(&ins, &mut out_f);
        f.process(&ins, &mut out_c).unwrap();
        for k in 0..n {
            let (a, b) = (out_f[k], out_c[k]);
            assert!((a - b).abs() <= 1e-9 * (1.0 + b.abs()), "{}: floor {a} and filter {b} differ at sample {k}", c.name);
        }
    }
    let mut t = Timings { floor: vec![Vec::new(); cases.len()], core: vec![Vec::new(); cases.len()] };
    for r in 0..rounds {
        for (i, (c, f)) in cases.iter_mut().zip(filters.iter_mut()).enumerate() {
            let ins: Vec<&[f64]> = c.inputs.iter().map(|&i| sig[i].as_slice()).collect();
            // A timing is the fastest of REPS back-to-back runs of `calls`
            // calls: a run preempted by another process is dropped.
            let mut time_floor = || {
                let mut best = f64::INFINITY;
                for _ in 0..REPS {
                    let t0 = Instant::now();
                    for _ in 0..calls {
                        (c.floor)(black_box(&ins), &mut out_f);
                        black_box(&mut out_f);
                    }
                    best = best.min(t0.elapsed().as_secs_f64() * 1e9 / (n * calls) as f64);
                }
                best
            };
            let mut time_core = || {
                let mut best = f64::INFINITY;
                for _ in 0..REPS {
                    let t0 = Instant::now();
                    for _ in 0..calls {
                        f.reset();
                        f.process(black_box(&ins), &mut out_c).unwrap();
                        black_box(&mut out_c);
                    }
                    best = best.min(t0.elapsed().as_secs_f64() * 1e9 / (n * calls) as f64);
                }
                best
            };
            let (a, b) = if r % 2 == 0 {
                let a = time_floor();
                (a, time_core())
            } else {
                let b = time_core();
                (time_floor(), b)
            };
            t.floor[i].push(a);
            t.core[i].push(b);
        }
    }
    t
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (mut samples, mut rounds, mut quick, mut json) = (1_000_000usize, 21usize, false, false);
    let mut only: Option<String> = None;
    let mut i = 0;
    while i < args.len() {
        let val = args.get(i + 1).cloned().unwrap_or_default();
        match args[i].as_str() {
            "--samples" => {
                samples = val.parse::<f64>().map(|x| x as usize).unwrap_or_else(|_| usage(&val));
                i += 1;
            }
            "--rounds" => {
                rounds = val.parse().unwrap_or_else(|_| usage(&val));
                i += 1;
            }
            "--only" => {
                only = Some(val);
                i += 1;
            }
            "--quick" => quick = true,
            "--json" => json = true,
            "-h" | "--help" => {
                println!("usage: bench_filters [--samples N (1e6)] [--rounds R (21)] [--quick] [--json] [--only SUBSTRING]");
                return;
            }
            other => usage(other),
        }
        i += 1;
    }
    if quick {
        samples = samples.min(200_000);
        rounds = 3;
    }
    let load_before = load_average();
    let mut cases = cases();
    // The McFarland and state-space cases are kept for their ratio.
    if let Some(o) = &only {
        cases.retain(|c| c.name.contains(o.as_str()) || c.name.starts_with("mcfarland (") || c.name.starts_with("state_space_coeff"));
    }
    let sizes = [(samples.max(16), 1usize), (4096, 16)];
    let mut results = Vec::new();
    for &(n, calls) in &sizes {
        let t = run_size(&mut cases, n, calls, rounds.max(1));
        results.push((n, calls, t));
    }
    // Memory traffic alone at the long length: sums of 2 and of 4 input
    // streams into one output (McFarland reads 2 streams, state_space_coeff
    // 4), the least any kernel reading them can cost.
    let streams = (!json).then(|| stream_floor(samples.max(16), rounds.max(1)));
    let load_after = load_average();
    let verdict = |ok: bool| if quick { "(quick: no verdict)" } else if ok { "met" } else { "NOT met" };
    let mcf = cases.iter().position(|c| c.name.starts_with("mcfarland (")).unwrap();
    let ssc = cases.iter().position(|c| c.name.starts_with("state_space_coeff")).unwrap();
    if json {
        let mut rows = Vec::new();
        for (n, calls, t) in &results {
            for (i, c) in cases.iter().enumerate() {
                let ratio: Vec<f64> = t.core[i].iter().zip(&t.floor[i]).map(|(a, b)| a / b).collect();
                let (fmin, fmed) = min_median(&t.floor[i]);
                let (cmin, cmed) = min_median(&t.core[i]);
                let (rmin, rmed) = min_median(&ratio);
                rows.push(serde_json::json!({"filter": c.name, "samples": n, "calls": calls, "floor_ns_min": fmin, "floor_ns_median": fmed,
                    "core_ns_min": cmin, "core_ns_median": cmed, "ratio_min": rmin, "ratio_median": rmed}));
            }
        }
        let mut ssc_rows = Vec::new();
        for (n, _, t) in &results {
            let ratio: Vec<f64> = t.core[ssc].iter().zip(&t.core[mcf]).map(|(a, b)| a / b).collect();
            let (rmin, rmed) = min_median(&ratio);
            ssc_rows.push(serde_json::json!({"samples": n, "ratio_min": rmin, "ratio_median": rmed}));
        }
        let doc = serde_json::json!({"rounds": rounds, "quick": quick, "load_before": load_before, "load_after": load_after, "rows": rows, "ssc_vs_mcfarland": ssc_rows});
        println!("{doc}");
        return;
    }
    println!("fixed runtime filters: Filter::process (Rust API, one channel) against a floor, the same arithmetic as a tight loop");
    println!("goal (issue 13): core/floor <= 2 for every fixed filter; state_space_coeff <= mcfarland per sample");
    println!("{} interleaved rounds; ratios per round, min / median; load average before {load_before}, after {load_after}", rounds);
    for (n, calls, t) in &results {
        println!();
        println!("{n} samples x {calls} call(s) per run, fastest of {REPS} runs per timing (ns/sample)");
        println!("| {:<30} | {:>15} | {:>15} | {:>15} | {:>5} | {:<19} |", "filter", "floor min / med", "core min / med", "core/floor", "goal", "verdict");
        println!("|{}|{}|{}|{}|{}|{}|", "-".repeat(32), "-".repeat(17), "-".repeat(17), "-".repeat(17), "-".repeat(7), "-".repeat(21));
        for (i, c) in cases.iter().enumerate() {
            let ratio: Vec<f64> = t.core[i].iter().zip(&t.floor[i]).map(|(a, b)| a / b).collect();
            let (fmin, fmed) = min_median(&t.floor[i]);
            let (cmin, cmed) = min_median(&t.core[i]);
            let (rmin, rmed) = min_median(&ratio);
            println!(
                "| {:<30} | {:>15} | {:>15} | {:>15} | {:>5} | {:<19} |",
                c.name,
                format!("{fmin:.2} / {fmed:.2}"),
                format!("{cmin:.2} / {cmed:.2}"),
                format!("{rmin:.2} / {rmed:.2}"),
                "<= 2",
                verdict(rmed <= 2.0)
            );
        }
        let ratio: Vec<f64> = t.core[ssc].iter().zip(&t.core[mcf]).map(|(a, b)| a / b).collect();
        let (rmin, rmed) = min_median(&ratio);
        println!(
            "| {:<30} | {:>15} | {:>15} | {:>15} | {:>5} | {:<19} |",
            "state_space_coeff / mcfarland",
            "(both core)",
            "",
            format!("{rmin:.2} / {rmed:.2}"),
            "<= 1",
            verdict(rmed <= 1.0)
        );
    }
    if let Some([two, four]) = streams {
        println!();
        println!("memory traffic alone, {} samples: out = a + b (2 input streams, as McFarland) {:.2} / {:.2} ns/sample ({:.1} GB/s read+written at the min),", samples.max(16), two.0, two.1, 24.0 / two.0);
        println!("out = a + b + c + d (4 input streams, as state_space_coeff) {:.2} / {:.2} ns/sample ({:.1} GB/s): the 4-stream floor is {:.2}x the 2-stream one (median)", four.0, four.1, 40.0 / four.0, four.1 / two.1);
        // The goal against what reading four streams costs at this length:
        // above 1, no kernel that reads state_space_coeff's inputs can meet it.
        let (_, mcf_med) = min_median(&results[0].2.core[mcf]);
        let (_, ssc_med) = min_median(&results[0].2.core[ssc]);
        println!(
            "at {} samples: the 4-stream traffic alone is {:.2}x McFarland's whole cost (median); state_space_coeff is {:.2}x that traffic",
            samples.max(16),
            four.1 / mcf_med,
            ssc_med / four.1
        );
    }
}

/// ns/sample (min, median over interleaved rounds) of `out = a + b` and of
/// `out = ((a + b) + c) + d` over `n` samples.
fn stream_floor(n: usize, rounds: usize) -> [(f64, f64); 2] {
    let sig = signals(n);
    let mut out = vec![0.0; n];
    let mut t: [Vec<f64>; 2] = Default::default();
    for r in 0..rounds {
        for w in 0..2 {
            let which = (w + r) % 2;
            let mut best = f64::INFINITY;
            for _ in 0..REPS {
                let t0 = Instant::now();
                let s = black_box(&sig);
                if which == 0 {
                    for ((o, &a), &b) in out.iter_mut().zip(&s[0]).zip(&s[1]) {
                        *o = a + b;
                    }
                } else {
                    for ((((o, &a), &b), &c), &d) in out.iter_mut().zip(&s[0]).zip(&s[1]).zip(&s[2]).zip(&s[3]) {
                        *o = ((a + b) + c) + d;
                    }
                }
                black_box(&mut out);
                best = best.min(t0.elapsed().as_secs_f64() * 1e9 / n as f64);
            }
            t[which].push(best);
        }
    }
    [min_median(&t[0]), min_median(&t[1])]
}

fn usage(arg: &str) -> ! {
    eprintln!("bench_filters: bad argument {arg:?}; usage: bench_filters [--samples N] [--rounds R] [--quick] [--json] [--only SUBSTRING]");
    std::process::exit(2);
}
