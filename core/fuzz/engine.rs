//! Recovery fuzz of every runtime kind: the engine shared by the short run in
//! `cargo test` (`tests/fuzz_recovery.rs`) and the campaign of `make fuzz`
//! (`examples/fuzz.rs`).
//!
//! A *trial* feeds a filter an optional stretch of normal input (the
//! history), then an adversarial stretch, then a normal *tail*, and compares
//! the tail's outputs with those of a fresh filter fed the tail alone. The
//! adversarial stretch is of one of three classes:
//!
//! * `nonfinite`: every frame has at least one NaN or infinite input; the
//!   other inputs are anything;
//! * `huge`: every frame has at least one finite input beyond `max_abs` (up to
//!   `f64::MAX`, 8.7e307, ...) or a non-finite one;
//! * `garbage`: every input of every frame is drawn independently: non-finite,
//!   beyond `max_abs`, any finite magnitude within it (subnormals to
//!   `max_abs` itself), or the normal signal with spikes. Frames may be all
//!   finite, so this input enters the filters' memories.
//!
//! Recorded per trial: panics (or a non-OK status through the C ABI),
//! non-finite outputs (anywhere: the hold makes every output finite), and
//! the frames to recover: the first tail frame from which on every output
//! equals the fresh filter's to `TOL` relative (`|a - b| <= TOL max(|b|, s)`,
//! `s` the tail's amplitude). The recovery bound of each kind and class (see
//! `spec.rs`, `docs/robustness.md`) is the assertion; `None` marks a class
//! whose recovery is not promised (a memory that keeps any finite input by
//! design), for which the measured value is only reported.
#![allow(dead_code, unsafe_code, clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

use std::ffi::CString;
use std::fs;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;

use delaycomp::ffi::*;
use delaycomp::spike::DEFAULT_MD_WINDOW_FRAMES;
use delaycomp::Filter;

/// Relative tolerance of "equals a fresh filter".
pub const TOL: f64 = 1e-6;
/// Frames a tail runs past its bound, so "from then on" is tested.
pub const MARGIN: usize = 300;
/// Frame period of the tails (60 Hz; the designs of testdata/vectors are for it).
pub const FRAME_S: f64 = 1.0 / 60.0;

/// SplitMix64: a small, seedable generator (no dependency in the campaign).
#[derive(Debug, Clone)]
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    /// Uniform integer in lo..=hi.
    pub fn int(&mut self, lo: usize, hi: usize) -> usize {
        lo + (self.next_u64() % (hi - lo + 1) as u64) as usize
    }
    pub fn sign(&mut self) -> f64 {
        if self.next_u64() & 1 == 0 {
            1.0
        } else {
            -1.0
        }
    }
    /// Log-uniform magnitude in [10^lo, 10^hi] with a random sign.
    pub fn log_uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.sign() * 10f64.powf(self.range(lo, hi)).min(f64::MAX)
    }
}

/// The adversarial classes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Class {
    NonFinite,
    Huge,
    Garbage,
}

pub const CLASSES: [Class; 3] = [Class::NonFinite, Class::Huge, Class::Garbage];

impl Class {
    pub fn name(self) -> &'static str {
        match self {
            Class::NonFinite => "nonfinite",
            Class::Huge => "huge",
            Class::Garbage => "garbage",
        }
    }
}

/// One kind under test and its promised bounds (frames to recover).
#[derive(Debug, Clone)]
pub struct Kind {
    pub label: String,
    pub design: String,
    /// Classes nonfinite/huge, started fresh (no history before them).
    pub bound_clean: Option<usize>,
    /// Classes nonfinite/huge after a stretch of normal history.
    pub bound_clean_history: Option<usize>,
    /// Class garbage (with or without history).
    pub bound_garbage: Option<usize>,
}

impl Kind {
    pub fn bound(&self, class: Class, history: bool) -> Option<usize> {
        match (class, history) {
            (Class::Garbage, _) => self.bound_garbage,
            (_, false) => self.bound_clean,
            (_, true) => self.bound_clean_history,
        }
    }
    /// Tail length for a trial: past the bound by MARGIN, or a fixed length
    /// when nothing is promised (the recovery is then only measured).
    pub fn tail_len(&self, class: Class, history: bool) -> usize {
        match self.bound(class, history) {
            Some(b) => b + MARGIN,
            None => 6000,
        }
    }
}

fn vectors_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../testdata/vectors")
}

fn vector(name: &str) -> serde_json::Value {
    let text = fs::read_to_string(vectors_dir().join(format!("{name}.json"))).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// Spectral radius of the denominator a (z^-1 coefficients) by the roots of
/// `z^n + a1 z^(n-1) + ... + an` (companion power iteration is fragile for
/// complex pairs; orders here are <= 2, solved in closed form).
fn pole_radius(a: &[f64]) -> f64 {
    let a: Vec<f64> = a.iter().map(|x| x / a[0]).collect();
    match a.len() {
        1 => 0.0,
        2 => a[1].abs(),
        3 => {
            let (p, q) = (a[1], a[2]);
            let disc = p * p - 4.0 * q;
            if disc < 0.0 {
                q.sqrt()
            } else {
                ((-p + disc.sqrt()) / 2.0).abs().max(((-p - disc.sqrt()) / 2.0).abs())
            }
        }
        _ => panic!("fuzz engine: IIR order above 2 not tabled"),
    }
}

/// The documented IIR bound: `order + (log10(G max_abs / s) + 6) / -log10(rho)`
/// with `G = (sum|b| + sum|a|) / (1 - rho)^order` (a bound on the state's
/// response to any input within max_abs) and `s = 0.5`, the smallest tail
/// amplitude of the fuzz.
pub fn iir_bound(b: &[f64], a: &[f64], max_abs: f64) -> usize {
    let rho = pole_radius(a);
    let order = b.len().max(a.len()) - 1;
    if rho == 0.0 {
        return order;
    }
    let g = (b.iter().map(|x| x.abs()).sum::<f64>() + a.iter().map(|x| x.abs()).sum::<f64>()) / (1.0 - rho).powi(order as i32);
    order + (((g * max_abs / 0.5).log10() + 6.0) / -rho.log10()).ceil() as usize
}

/// The leak bound of a state-space integral: `(tau / T) (ln(|c4| w max_abs tau / s) + 14)`.
pub fn leak_bound(c4: f64, weight: f64, tau_s: f64, frame_s: f64, max_abs: f64) -> usize {
    ((tau_s / frame_s) * ((c4.abs() * weight.abs() * max_abs * tau_s / 0.5).ln() + 14.0)).ceil() as usize
}

const MAX_ABS: f64 = delaycomp::spec::DEFAULT_MAX_ABS;

/// Every runtime kind, with the designs of testdata/vectors (and a few
/// variants: a leaky integral, spike reduction's window).
pub fn kinds() -> Vec<Kind> {
    let mut out = Vec::new();
    let mut add = |label: &str, design: serde_json::Value, clean: Option<usize>, hist: Option<usize>, garbage: Option<usize>| {
        out.push(Kind { label: label.to_string(), design: design.to_string(), bound_clean: clean, bound_clean_history: hist, bound_garbage: garbage });
    };
    let all = |b: usize| (Some(b), Some(b), Some(b));
    let (c, h, g) = all(5);
    add("delay_line", vector("delay_line_5"), c, h, g);
    let (c, h, g) = all(3);
    add("fractional_delay", vector("fractional_delay_2p4"), c, h, g);
    for (label, name) in [("pade_delay", "pade_delay_25ms"), ("leadlag", "leadlag_tustin")] {
        let d = vector(name);
        let vecf = |k: &str| d[k].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect::<Vec<f64>>();
        let (c, h, g) = all(iir_bound(&vecf("b"), &vecf("a"), MAX_ABS));
        add(label, d.clone(), c, h, g);
    }
    let (c, h, g) = all(0);
    add("extrapolator", vector("extrapolator_200ms"), c, h, g);
    let (c, h, g) = all(2);
    add("mcfarland", vector("mcfarland_200ms"), c, h, g);
    // Spike reduction: the inner's settling (2 frames) + 1 unlimited frame,
    // and after history or garbage md's window + 1; plus the frames for the
    // output recursion to meet the fresh one at a frame neither limits (each
    // re-anchors after max_limited_frames limited frames in a row).
    let sync = 2 * delaycomp::spike::DEFAULT_MAX_LIMITED_FRAMES;
    let w = DEFAULT_MD_WINDOW_FRAMES;
    add("spike_reduction", vector("mcfarland_sr_200ms"), Some(3 + sync), Some(3 + w + 1 + sync), Some(3 + w + 1 + sync));
    for alg in ["rls", "rls_forgetting", "kaczmarz", "sa", "sa_forgetting", "lms", "robbins_monro"] {
        let d = vector(&format!("adaptive_{alg}_12"));
        // After normal history or finite garbage the learnt theta is memory
        // by design (forgetting variants forget P geometrically, but theta in
        // weakly excited directions only as fast as the excitation): measured,
        // not promised.
        add(&format!("adaptive {alg}"), d, Some(0), None, None);
    }
    // The change-detecting RLS (src/change.rs): its detector's statistic and warm-up are
    // memory like theta, so recovery is measured, not promised; finiteness is checked.
    let inner = vector("adaptive_rls_forgetting_12");
    add("change_detecting rls_forgetting", serde_json::json!({"kind": "change_detecting", "inner": inner}), None, None, None);
    for (label, name) in [
        ("state_space_coeff cphs2017", "state_space_coeff_cphs2017_plant"),
        ("state_space cphs2017", "state_space_full_cphs2017_plant"),
    ] {
        // Integral weights or c4 of 0: memoryless.
        let (c, h, g) = all(0);
        add(label, vector(name), c, h, g);
    }
    for (label, name) in [("state_space_coeff model_ii", "state_space_coeff_model_ii"), ("state_space model_ii", "state_space_full_model_ii")] {
        let d = vector(name);
        add(label, d.clone(), Some(0), Some(0), None);
        let tau = 5.0;
        let mut leaky = d.clone();
        leaky["integral_leak_s"] = tau.into();
        // c4 of the full form: its equivalent coefficient (c_out . Phi . map[:, 4]).
        let c4 = if name.contains("coeff") { d["c"][4].as_f64().unwrap() } else { full_c4(&d) };
        add(&format!("{label} leak 5 s"), leaky, Some(0), Some(0), Some(leak_bound(c4, 1.0, tau, FRAME_S, MAX_ABS)));
    }
    // The gain-scheduled kind (src/scheduled.rs): Model II's row and two
    // perturbed rows over s in [0, 2]; the tails' s sweeps past both ends.
    let d = vector("state_space_coeff_model_ii");
    let c: Vec<f64> = d["c"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    let rows: Vec<Vec<f64>> = [1.0, 1.1, 0.8].iter().map(|g| c.iter().map(|x| x * g).collect()).collect();
    let sched = serde_json::json!({"kind": "state_space_scheduled", "schedule": [0.0, 1.0, 2.0], "c": rows,
        "frame_s": FRAME_S, "integral_u_weight": [1.0, 1.2, 0.7], "integral_y_weight": [0.0, -0.1, 0.0]});
    add("state_space_scheduled", sched.clone(), Some(0), Some(0), None);
    let mut leaky = sched;
    leaky["integral_leak_s"] = 5.0.into();
    // Worst row: |c4| 1.1 c4, weight |w_u| + |w_y| 1.3.
    add("state_space_scheduled leak 5 s", leaky, Some(0), Some(0), Some(leak_bound(1.1 * c[4], 1.3, 5.0, FRAME_S, MAX_ABS)));
    // The pose kinds (src/pose.rs): seven inputs (ten with a gyro), seven outputs.
    for (label, design, clean, hist, garbage) in pose_kinds() {
        add(label, design, clean, hist, garbage);
    }
    // A bank (one design per channel, three channels): each channel recovers as
    // its design does, so the bank within the largest of their bounds.
    let bank = serde_json::json!({"kind": "bank", "names": ["roll", "pitch", "yaw"],
        "channels": [vector("extrapolator_200ms"), vector("mcfarland_200ms"), vector("state_space_coeff_cphs2017_plant")]});
    let (c, h, g) = all(2);
    add("bank extrapolator/mcfarland/ssc", bank, c, h, g);
    out
}

/// The pose kinds under test and their bounds (frames to recover), with the
/// reason for each (`docs/robustness.md`).
fn pose_kinds() -> Vec<(&'static str, serde_json::Value, Option<usize>, Option<usize>, Option<usize>)> {
    let base = |kind: &str| serde_json::json!({"kind": kind, "frame_s": FRAME_S, "horizon_s": 0.05});
    let with = |mut d: serde_json::Value, extra: serde_json::Value| {
        for (k, v) in extra.as_object().unwrap() {
            d[k] = v.clone();
        }
        d
    };
    vec![
        // Rates by a backward difference: the output depends on the last two
        // samples only.
        ("pose_constant_velocity", base("pose_constant_velocity"), Some(1), Some(1), Some(1)),
        // With a gyro: the current sample only (and the previous one for v).
        ("pose_constant_velocity gyro", with(base("pose_constant_velocity"), serde_json::json!({"rates": "gyro"})), Some(1), Some(1), Some(1)),
        // IEEE 1278.1 RVW: velocity and acceleration by differences, three samples.
        ("pose_dis rvw", with(base("pose_dis"), serde_json::json!({"model": "rvw"})), Some(2), Some(2), Some(2)),
        // Double exponential smoothing forgets as k (1 - alpha)^k: a held error
        // of up to max_abs = 1e9 on a tail of amplitude 0.5 is below 1e-6
        // relative once k 0.5^k < 5e-16, k = 57 (measured: 56); bound 80.
        ("pose_desp", with(base("pose_desp"), serde_json::json!({"alpha": 0.5})), Some(80), Some(80), Some(80)),
        // Per-axis Kalman filters forget at their steady-state closed-loop
        // pole; for these noise settings the campaign measures at most 294
        // frames (the bound is empirical, with a margin: 400).
        (
            "pose_kalman cv",
            with(base("pose_kalman"), serde_json::json!({"model": "cv", "q_orientation": 1.0, "r_orientation": 1e-4, "q_position": 1.0, "r_position": 1e-4})),
            Some(400),
            Some(400),
            Some(400),
        ),
        // The report's McFarland on each component of theta and p: one frame
        // for the increment from the previous sample, then the inner's two
        // taps of history.
        (
            "pose_tangent mcfarland",
            serde_json::json!({"kind": "pose_tangent", "frame_s": FRAME_S, "inner": vector("mcfarland_200ms")}),
            Some(3),
            Some(3),
            Some(3),
        ),
    ]
}

fn full_c4(d: &serde_json::Value) -> f64 {
    let m = |k: &str| -> Vec<Vec<f64>> {
        d[k].as_array().unwrap().iter().map(|r| r.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()).collect()
    };
    let (phi, map) = (m("phi"), m("state_map"));
    let c_out: Vec<f64> = d["c_out"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    let n = phi.len();
    let mut c4 = 0.0;
    for i in 0..n {
        for j in 0..n {
            c4 += c_out[i] * phi[i][j] * map[j][4];
        }
    }
    c4
}

/// A normal signal for `ni` inputs: a random sum of sinusoids y, its exact
/// derivatives, and a control u; amplitude in [0.5, 2].
pub struct Normal {
    amp: [f64; 3],
    w: [f64; 3],
    ph: [f64; 3],
    offset: f64,
    u_w: f64,
    pub scale: f64,
}

impl Normal {
    pub fn new(rng: &mut Rng) -> Self {
        let total = rng.range(0.5, 2.0);
        let mut amp = [rng.unit() + 0.2, rng.unit() * 0.5, rng.unit() * 0.3];
        let s: f64 = amp.iter().sum();
        for a in &mut amp {
            *a *= total / s;
        }
        Normal {
            amp,
            w: [rng.range(0.3, 1.5), rng.range(1.5, 4.0), rng.range(4.0, 9.0)],
            ph: [rng.range(0.0, 6.3), rng.range(0.0, 6.3), rng.range(0.0, 6.3)],
            offset: rng.range(-0.3, 0.3),
            u_w: rng.range(0.5, 3.0),
            scale: total,
        }
    }
    /// Inputs of frame k (names as the filter's: x | y | y, dy | y, dy, ddy, u | y, dy, ddy, u, s;
    /// the pose kinds' qw, qx, qy, qz, px, py, pz [, wx, wy, wz]).
    pub fn frame(&self, k: usize, ni: usize, out: &mut [f64]) {
        let t = k as f64 * FRAME_S;
        if ni >= 7 {
            // A pose: the rotation q = exp(r), r's components sinusoids of
            // the three frequencies (|r| up to about 1.5 rad); the position the
            // same sinusoids at the signal's scale; a gyro's body rates the
            // components of r's rate (a smooth, normal-sized signal: recovery
            // is measured against a fresh filter, not against the truth).
            let mut r = [0.0; 3];
            let mut dr = [0.0; 3];
            let mut p = [0.0; 3];
            for i in 0..3 {
                let a = self.w[i] * t + self.ph[i];
                r[i] = 0.5 * a.sin();
                dr[i] = 0.5 * self.w[i] * a.cos();
                p[i] = self.offset + self.scale * (self.w[(i + 1) % 3] * t + self.ph[i]).sin();
            }
            let q = delaycomp::pose::qexp(&r);
            out[..4].copy_from_slice(&q);
            out[4..7].copy_from_slice(&p);
            if ni == 10 {
                out[7..10].copy_from_slice(&dr);
            }
            return;
        }
        let (mut y, mut dy, mut ddy) = (self.offset, 0.0, 0.0);
        for i in 0..3 {
            let a = self.w[i] * t + self.ph[i];
            y += self.amp[i] * a.sin();
            dy += self.amp[i] * self.w[i] * a.cos();
            ddy -= self.amp[i] * self.w[i] * self.w[i] * a.sin();
        }
        let u = 0.5 * self.scale * (self.u_w * t).sin();
        // A fifth input for the scheduled kind: a slow scheduling variable.
        let s = 1.0 + 1.3 * (0.37 * t + self.ph[0]).sin();
        let all = [y, dy, ddy, u, s];
        out[..ni].copy_from_slice(&all[..ni]);
    }
}

/// One adversarial input value of `class`. `forced` asks for a value the
/// guard must replace (non-finite, or beyond max_abs for `Huge`).
pub fn adversarial(rng: &mut Rng, class: Class, forced: bool, normal: f64) -> f64 {
    let nonfinite = |rng: &mut Rng| [f64::NAN, f64::INFINITY, f64::NEG_INFINITY][rng.int(0, 2)];
    let huge = |rng: &mut Rng| match rng.int(0, 5) {
        0 => rng.sign() * f64::MAX,
        1 => rng.sign() * 8.7e307,
        2 => rng.sign() * MAX_ABS * (1.0 + f64::EPSILON * 4.0),
        _ => rng.log_uniform(9.0001, 308.25),
    };
    let within = |rng: &mut Rng| match rng.int(0, 7) {
        0 => 0.0,
        1 => rng.sign() * MAX_ABS,
        2 => rng.sign() * f64::MIN_POSITIVE * rng.unit(), // subnormal
        3 => rng.log_uniform(-300.0, 9.0),
        4 => rng.log_uniform(-3.0, 3.0),
        5 => rng.log_uniform(6.0, 9.0),
        _ => normal + rng.log_uniform(-2.0, 2.0),
    };
    match (class, forced) {
        (Class::NonFinite, true) => nonfinite(rng),
        (Class::Huge, true) => {
            if rng.int(0, 3) == 0 {
                nonfinite(rng)
            } else {
                huge(rng)
            }
        }
        (Class::Garbage, _) | (_, false) => match rng.int(0, 3) {
            0 if class == Class::Garbage => nonfinite(rng),
            1 if class == Class::Garbage => huge(rng),
            2 => within(rng),
            _ => {
                if rng.int(0, 9) == 0 {
                    normal + rng.log_uniform(0.0, 3.0)
                } else {
                    normal
                }
            }
        },
    }
}

/// What one trial found.
#[derive(Debug, Clone, Default)]
pub struct Outcome {
    pub samples: u64,
    pub panicked: bool,
    pub bad_status: bool,
    pub nonfinite_outputs: u64,
    /// Frames to recover; None when the tail ended before the match held for
    /// the last 100 frames.
    pub recover: Option<usize>,
    /// Largest relative difference over the last 100 tail frames.
    pub final_rel: f64,
}

/// A filter driven either through the Rust API or the C ABI.
enum Driver {
    Rust(Filter),
    C(*mut DcFilter),
}

impl Driver {
    fn new(design: &str, c_abi: bool) -> Self {
        if c_abi {
            let j = CString::new(design).unwrap();
            let mut f: *mut DcFilter = std::ptr::null_mut();
            let st = unsafe { dc_filter_new(j.as_ptr(), 1, &mut f, std::ptr::null_mut(), 0) };
            assert_eq!(st, DcStatus::Ok);
            Driver::C(f)
        } else {
            Driver::Rust(Filter::from_json(design, 1).unwrap())
        }
    }
    /// Run a block of `frames` frames; false on a non-OK status.
    fn process(&mut self, sig: &[Vec<f64>], frames: usize, out: &mut [f64]) -> bool {
        match self {
            Driver::Rust(f) => {
                let sl: Vec<&[f64]> = sig.iter().map(|s| s.as_slice()).collect();
                f.process(&sl, out).is_ok()
            }
            Driver::C(f) => {
                let ptrs: Vec<*const f64> = sig.iter().map(|s| s.as_ptr()).collect();
                unsafe { dc_filter_process(*f, ptrs.as_ptr(), ptrs.len(), frames, out.as_mut_ptr()) == DcStatus::Ok }
            }
        }
    }
    fn step(&mut self, x: &[f64], out: &mut [f64]) -> bool {
        match self {
            Driver::Rust(f) => f.step(x, out).is_ok(),
            Driver::C(f) => unsafe { dc_filter_step(*f, x.as_ptr(), x.len(), out.as_mut_ptr(), out.len()) == DcStatus::Ok },
        }
    }
}

impl Drop for Driver {
    fn drop(&mut self) {
        if let Driver::C(f) = self {
            unsafe { dc_filter_free(*f) };
        }
    }
}

/// Feed `frames` (one Vec per input, sample-major over `nch` channels) in
/// random blocks, or frame by frame; returns the outputs (`no` per channel
/// and frame).
fn feed(d: &mut Driver, sig: &[Vec<f64>], nch: usize, no: usize, rng: &mut Rng, o: &mut Outcome) -> Vec<f64> {
    let n = sig[0].len() / nch;
    let ni = sig.len();
    let w = nch * no;
    let mut out = vec![0.0; n * w];
    let mut k = 0;
    while k < n {
        let len = match rng.int(0, 3) {
            0 => 1,
            1 => rng.int(1, 17),
            _ => rng.int(1, 4000),
        }
        .min(n - k);
        if len == 1 && rng.int(0, 1) == 0 {
            // step is channel-major: x[ch * ni + i].
            let x: Vec<f64> = (0..nch * ni).map(|j| sig[j % ni][k * nch + j / ni]).collect();
            o.bad_status |= !d.step(&x, &mut out[k * w..(k + 1) * w]);
        } else {
            let block: Vec<Vec<f64>> = sig.iter().map(|s| s[k * nch..(k + len) * nch].to_vec()).collect();
            o.bad_status |= !d.process(&block, len, &mut out[k * w..(k + len) * w]);
        }
        k += len;
    }
    out
}

/// One trial of `kind` with adversarial `class`; `history` puts a stretch of
/// normal input first; `c_abi` drives the filter under test through the C ABI.
pub fn trial(kind: &Kind, class: Class, history: bool, c_abi: bool, rng: &mut Rng) -> Outcome {
    let mut o = Outcome::default();
    let mut rng2 = rng.clone();
    let res = catch_unwind(AssertUnwindSafe(|| {
        let probe = Filter::from_json(&kind.design, 1).unwrap();
        // A bank runs one channel per design; a pose kind writes 7 outputs.
        let (ni, nch, no) = (probe.inputs().len(), probe.channels(), probe.n_outputs());
        let w = nch * no;
        let pre_sig: Vec<Normal> = (0..nch).map(|_| Normal::new(&mut rng2)).collect();
        let tail_sig: Vec<Normal> = (0..nch).map(|_| Normal::new(&mut rng2)).collect();
        let n_pre = if history { rng2.int(50, 2000) } else { 0 };
        let n_adv = rng2.int(1, 400);
        let n_tail = kind.tail_len(class, history);
        // Sample-major: sig[i][k * nch + ch].
        let mut sig = vec![Vec::with_capacity((n_pre + n_adv + n_tail) * nch); ni];
        let mut buf = [0.0; 10];
        for k in 0..n_pre {
            for ps in &pre_sig {
                ps.frame(k, ni, &mut buf);
                for i in 0..ni {
                    sig[i].push(buf[i]);
                }
            }
        }
        for k in 0..n_adv {
            for ps in &pre_sig {
                ps.frame(n_pre + k, ni, &mut buf);
                let forced = rng2.int(0, ni - 1);
                for i in 0..ni {
                    let v = adversarial(&mut rng2, class, i == forced, buf[i]);
                    sig[i].push(v);
                }
            }
        }
        let mut tail = vec![Vec::with_capacity(n_tail * nch); ni];
        for k in 0..n_tail {
            for ts in &tail_sig {
                ts.frame(k, ni, &mut buf);
                for i in 0..ni {
                    sig[i].push(buf[i]);
                    tail[i].push(buf[i]);
                }
            }
        }
        let mut d = Driver::new(&kind.design, c_abi);
        let out = feed(&mut d, &sig, nch, no, &mut rng2, &mut o);
        let mut fresh = Driver::new(&kind.design, false);
        let mut want = vec![0.0; n_tail * w];
        o.bad_status |= !fresh.process(&tail, n_tail, &mut want);
        o.samples = (sig[0].len() * ni) as u64;
        o.nonfinite_outputs = out.iter().filter(|v| !v.is_finite()).count() as u64;
        let got = &out[(n_pre + n_adv) * w..];
        let s = tail_sig.iter().map(|t| t.scale).fold(f64::INFINITY, f64::min);
        let mut last_bad = None;
        let mut final_rel: f64 = 0.0;
        for j in 0..n_tail * w {
            let k = j / w;
            let rel = (got[j] - want[j]).abs() / want[j].abs().max(s);
            if !(rel <= TOL) {
                last_bad = Some(k);
            }
            if k + 100 >= n_tail {
                final_rel = final_rel.max(if rel.is_nan() { f64::INFINITY } else { rel });
            }
        }
        o.final_rel = final_rel;
        o.recover = match last_bad {
            None => Some(0),
            Some(k) if k + 100 < n_tail => Some(k + 1),
            Some(_) => None,
        };
    }));
    o.panicked = res.is_err();
    *rng = rng2;
    o
}

/// Per kind and class: what a campaign found.
#[derive(Debug, Clone, Default)]
pub struct Tally {
    pub trials: u64,
    pub samples: u64,
    pub panics: u64,
    pub bad_status: u64,
    pub nonfinite_outputs: u64,
    /// Worst frames to recover over the trials that recovered.
    pub worst_recover: usize,
    /// Trials whose tail ended unrecovered.
    pub unrecovered: u64,
    /// Trials beyond the promised bound (recovered late or not at all).
    pub beyond_bound: u64,
    /// Largest relative difference at the end of a tail.
    pub worst_final_rel: f64,
}

impl Tally {
    pub fn add(&mut self, o: &Outcome, bound: Option<usize>) {
        self.trials += 1;
        self.samples += o.samples;
        self.panics += o.panicked as u64;
        self.bad_status += o.bad_status as u64;
        self.nonfinite_outputs += o.nonfinite_outputs;
        self.worst_final_rel = self.worst_final_rel.max(o.final_rel);
        match o.recover {
            Some(r) => self.worst_recover = self.worst_recover.max(r),
            None => self.unrecovered += 1,
        }
        if let Some(b) = bound {
            if o.panicked || o.recover.is_none_or(|r| r > b) {
                self.beyond_bound += 1;
            }
        }
    }
}

/// Run trials of `kind` until `samples` samples (at least `min_trials` per
/// class, with and without history, every fourth through the C ABI).
/// Returns one tally per (class, history).
pub fn campaign(kind: &Kind, samples: u64, min_trials: u64, seed: u64) -> Vec<(Class, bool, Tally)> {
    let mut rng = Rng(seed);
    let mut tallies: Vec<(Class, bool, Tally)> = Vec::new();
    for class in CLASSES {
        for history in [false, true] {
            tallies.push((class, history, Tally::default()));
        }
    }
    let mut total = 0u64;
    let mut i = 0u64;
    while total < samples || tallies.iter().any(|t| t.2.trials < min_trials) {
        let slot = (i % tallies.len() as u64) as usize;
        let (class, history) = (tallies[slot].0, tallies[slot].1);
        let o = trial(kind, class, history, i % 4 == 3, &mut rng);
        total += o.samples;
        if std::env::var_os("FUZZ_VERBOSE").is_some() {
            if let Some(b) = kind.bound(class, history) {
                if o.recover.is_none_or(|r| r > b) {
                    eprintln!("{}: {} history={history} trial {i}: recover {:?}, final rel {:.2e}", kind.label, class.name(), o.recover, o.final_rel);
                }
            }
        }
        tallies[slot].2.add(&o, kind.bound(class, history));
        i += 1;
    }
    tallies
}
