//! PyO3 bindings: the native module `delaycomp._core`. The Python package wraps
//! [`PyFilter`] in friendlier per-kind classes (`delaycomp.filters`).

use numpy::{IntoPyArray, PyArrayDyn, PyArrayMethods, PyReadonlyArray1, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::filter::Filter;

fn to_py(e: crate::Error) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A runtime filter built from a JSON design, on `channels` independent channels.
#[pyclass(name = "Filter", module = "delaycomp._core")]
struct PyFilter {
    inner: Filter,
}

impl PyFilter {
    /// Check the signal arrays of `process`: one per input, equal shapes that
    /// fit the channel count, C-contiguous. Returns the shape and the slices.
    fn check_signals<'a, 'py>(&self, signals: &'a [PyReadonlyArrayDyn<'py, f64>]) -> PyResult<(Vec<usize>, Vec<&'a [f64]>)> {
        let inputs = self.inner.inputs();
        if signals.len() != inputs.len() {
            return Err(PyValueError::new_err(format!(
                "process needs {} signal(s) {inputs:?}, got {}",
                inputs.len(),
                signals.len()
            )));
        }
        let shape: Vec<usize> = signals[0].shape().to_vec();
        let mut slices = Vec::with_capacity(signals.len());
        for (i, s) in signals.iter().enumerate() {
            if s.shape() != shape.as_slice() {
                return Err(PyValueError::new_err(format!(
                    "signal '{}' has shape {:?}, signal '{}' {:?}",
                    inputs[i],
                    s.shape(),
                    inputs[0],
                    shape
                )));
            }
            slices.push(s.as_slice()?);
        }
        let nc = self.inner.channels();
        match shape.len() {
            1 if nc == 1 => {}
            2 if shape[1] == nc => {}
            _ => {
                return Err(PyValueError::new_err(format!(
                    "signals of shape {shape:?} do not fit a filter of {nc} channel(s): use (n,) for one channel or (n, {nc})"
                )))
            }
        }
        Ok((shape, slices))
    }
}

#[pymethods]
impl PyFilter {
    #[new]
    #[pyo3(signature = (design, channels = 1))]
    fn new(design: &str, channels: usize) -> PyResult<Self> {
        Ok(PyFilter { inner: Filter::from_json(design, channels).map_err(to_py)? })
    }

    /// One frame. `x` holds channels * n_inputs float64 values, channel-major.
    /// Returns the `channels` outputs.
    fn step<'py>(&mut self, py: Python<'py>, x: PyReadonlyArray1<'py, f64>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let (nc, no) = (self.inner.channels(), self.inner.n_outputs());
        let mut out = vec![0.0; nc * no];
        let xs = x.as_slice()?;
        self.inner.step(xs, &mut out).map_err(to_py)?;
        // (channels,) for the scalar kinds, (channels, n_outputs) for the pose kinds.
        let shape = if no == 1 { vec![nc] } else { vec![nc, no] };
        out.into_pyarray(py).reshape(shape)
    }

    /// One frame of a single-channel filter from a list of floats: the cheap
    /// path for a per-sample Python loop.
    fn step_scalar(&mut self, x: Vec<f64>) -> PyResult<f64> {
        let mut out = [0.0];
        self.inner.step(&x, &mut out).map_err(to_py)?;
        Ok(out[0])
    }

    /// One frame of a single-channel filter on (y, y'): `step_scalar([y, dy])`
    /// without building a list (the simulation loop's per-frame call).
    fn step2(&mut self, y: f64, dy: f64) -> PyResult<f64> {
        let mut out = [0.0];
        self.inner.step(&[y, dy], &mut out).map_err(to_py)?;
        Ok(out[0])
    }

    /// One frame of a single-channel filter on (y, y', y'', u): `step_scalar([y,
    /// dy, ddy, u])` without building a list.
    fn step4(&mut self, y: f64, dy: f64, ddy: f64, u: f64) -> PyResult<f64> {
        let mut out = [0.0];
        self.inner.step(&[y, dy, ddy, u], &mut out).map_err(to_py)?;
        Ok(out[0])
    }

    /// Many frames. `signals` is one C-contiguous float64 array per input,
    /// each of shape (n,) for one channel or (n, channels). Returns the output
    /// in the shape of the first signal.
    fn process<'py>(
        &mut self,
        py: Python<'py>,
        signals: Vec<PyReadonlyArrayDyn<'py, f64>>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let (mut shape, slices) = self.check_signals(&signals)?;
        if self.inner.n_outputs() > 1 {
            // pose kinds: (n, n_outputs) or (n, channels, n_outputs)
            shape.push(self.inner.n_outputs());
        }
        // A numpy-allocated output: numpy backs large arrays with huge pages, which
        // saves the page faults of a Vec (a third of the cost of a delay line).
        // Safety: `process` writes every element before the array is returned, and no
        // other reference to the new array exists while the GIL is released.
        let out = unsafe { PyArrayDyn::<f64>::new(py, shape, false) };
        let buf = unsafe { out.as_slice_mut() }?;
        let inner = &mut self.inner;
        py.allow_threads(|| inner.process(&slices, buf)).map_err(to_py)?;
        Ok(out)
    }

    /// Like `process`, and also the coefficients after every frame: returns
    /// `(out, history)` with history of shape `shape + (n_coefficients,)`.
    fn process_history<'py>(
        &mut self,
        py: Python<'py>,
        signals: Vec<PyReadonlyArrayDyn<'py, f64>>,
    ) -> PyResult<(Bound<'py, PyArrayDyn<f64>>, Bound<'py, PyArrayDyn<f64>>)> {
        let (shape, slices) = self.check_signals(&signals)?;
        let ncoef = self.inner.n_coefficients();
        let mut hshape = shape.clone();
        hshape.push(ncoef);
        // Safety: as in `process`, every element of both arrays is written.
        let out = unsafe { PyArrayDyn::<f64>::new(py, shape, false) };
        let hist = unsafe { PyArrayDyn::<f64>::new(py, hshape, false) };
        let (obuf, hbuf) = unsafe { (out.as_slice_mut()?, hist.as_slice_mut()?) };
        let inner = &mut self.inner;
        py.allow_threads(|| inner.process_with_coefficients(&slices, obuf, hbuf)).map_err(to_py)?;
        Ok((out, hist))
    }

    /// Current coefficients of `channel` (see `Filter::coefficients` in Rust).
    #[pyo3(signature = (channel = 0))]
    fn coefficients(&self, channel: usize) -> PyResult<Vec<f64>> {
        Ok(self.inner.coefficients(channel).map_err(to_py)?.to_vec())
    }

    /// Covariance P of an adaptive predictor's `channel`, flattened row-major
    /// (m*m for RLS, 1 for SA, empty otherwise).
    #[pyo3(signature = (channel = 0))]
    fn covariance(&self, channel: usize) -> PyResult<Vec<f64>> {
        let mut buf = vec![0.0; self.inner.covariance_len()];
        self.inner.covariance(channel, &mut buf).map_err(to_py)?;
        Ok(buf)
    }

    /// Change detector state of `channel`: `[statistic, threshold, reference
    /// variance, alarms, armed]`, or None for kinds without a detector.
    #[pyo3(signature = (channel = 0))]
    fn detector_state(&self, channel: usize) -> PyResult<Option<Vec<f64>>> {
        Ok(self.inner.detector_state(channel).map_err(to_py)?.map(|s| s.to_vec()))
    }

    /// Forget all history.
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// The design as JSON text.
    fn to_json(&self) -> String {
        self.inner.to_json()
    }

    /// The design's kind.
    #[getter]
    fn kind(&self) -> String {
        self.inner.kind().to_string()
    }

    /// Names of the input signals, in order.
    #[getter]
    fn inputs(&self) -> Vec<&'static str> {
        self.inner.inputs().to_vec()
    }

    /// Outputs per channel and frame (1; 7 for the pose kinds).
    #[getter]
    fn n_outputs(&self) -> usize {
        self.inner.n_outputs()
    }

    /// Number of channels.
    #[getter]
    fn channels(&self) -> usize {
        self.inner.channels()
    }

    /// Non-finite input samples replaced by the last finite value.
    #[getter]
    fn nonfinite_count(&self) -> u64 {
        self.inner.nonfinite_count()
    }

    /// Finite input samples beyond max_abs replaced by the last accepted value.
    #[getter]
    fn rejected_count(&self) -> u64 {
        self.inner.rejected_count()
    }

    /// Frames at which spike reduction acted, over all channels.
    #[getter]
    fn spike_count(&self) -> u64 {
        self.inner.spike_count()
    }

    fn __repr__(&self) -> String {
        format!("_core.Filter({}, channels={})", self.inner.to_json(), self.inner.channels())
    }
}

/// IEEE 1278.1 dead reckoning of one entity state `t` s ahead: `state` is
/// `px, py, pz, qw, qx, qy, qz, vx, vy, vz, ax, ay, az, wx, wy, wz`; returns
/// `[qw, qx, qy, qz, px, py, pz]` (see `pose::dis_extrapolate` in Rust).
#[pyfunction]
fn dis_extrapolate(model: &str, state: Vec<f64>, t: f64) -> PyResult<Vec<f64>> {
    Ok(crate::pose::dis_extrapolate_state(model, &state, t).map_err(to_py)?.to_vec())
}

/// `dis_extrapolate` of many states: `states` (n, 16) and `t` (n,) C-contiguous;
/// returns an (n, 7) array.
#[pyfunction]
fn dis_extrapolate_many<'py>(
    py: Python<'py>,
    model: &str,
    states: PyReadonlyArrayDyn<'py, f64>,
    t: PyReadonlyArrayDyn<'py, f64>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let (s, tt) = (states.as_slice()?, t.as_slice()?);
    let mut out = vec![0.0; 7 * tt.len()];
    crate::pose::dis_extrapolate_many(model, s, tt, &mut out).map_err(to_py)?;
    out.into_pyarray(py).reshape(vec![tt.len(), 7])
}

/// Bench floor: ns per sample of the pose `kernel`'s arithmetic in a tight
/// loop without the Filter's conditioning (see `pose::floor`); `q` (n, 4)
/// and `p` (n, 3) C-contiguous, best of `repeats`.
#[doc(hidden)]
#[pyfunction]
#[pyo3(signature = (kernel, q, p, frame_s, horizon_s, repeats = 5))]
fn _bench_floor(kernel: &str, q: PyReadonlyArrayDyn<'_, f64>, p: PyReadonlyArrayDyn<'_, f64>, frame_s: f64, horizon_s: f64, repeats: usize) -> PyResult<f64> {
    let (qs, ps) = (q.as_slice()?, p.as_slice()?);
    crate::pose::floor::ns_per_sample(kernel, qs, ps, frame_s, horizon_s, repeats).map_err(to_py)
}

/// Native runtime core of delaycomp.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyFilter>()?;
    m.add_function(wrap_pyfunction!(dis_extrapolate, m)?)?;
    m.add_function(wrap_pyfunction!(dis_extrapolate_many, m)?)?;
    m.add_function(wrap_pyfunction!(_bench_floor, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("FORMAT_VERSION", crate::spec::FORMAT_VERSION)?;
    crate::python_bridge::register(m)?;
    register_piloted_loop(m)?;
    Ok(())
}

/// A pilot's arguments: `(b, a, error_scale, delay_frames, frac,
/// remnant_ratio, alpha, noise)` (see `piloted_loop::PilotStage::new`).
type PilotArgs = (Vec<f64>, Vec<f64>, f64, usize, f64, f64, f64, Vec<f64>);

fn pilot_stage(p: &PilotArgs) -> PyResult<crate::piloted_loop::PilotStage> {
    let (b, a, es, nd, frac, rr, alpha, noise) = p;
    crate::piloted_loop::PilotStage::new(b, a, *es, *nd, *frac, *rr, *alpha, noise).map_err(to_py)
}

/// The per-frame path of a piloted tracking run on JSBSim (observation,
/// compensator, visual delay, pilot, regulator, surface commands, logs: see
/// `piloted_loop` in Rust), driven from Rust: `run` reads JSBSim's property
/// nodes, writes the two controls and calls `fdm.run()` through the given
/// callables, frame after frame, without returning to the interpreter.
#[pyclass(name = "PilotedLoop", module = "delaycomp._core")]
struct PyPilotedLoop {
    inner: crate::piloted_loop::PilotedLoop,
    filter: Option<Py<PyFilter>>,
}

#[pymethods]
impl PyPilotedLoop {
    #[new]
    #[pyo3(signature = (commands, pilot, regulator, roll, rate, accel, half_dt_s, delay_frames, async_fracs, compensator, inputs, y0_other, trim_aileron, trim_elevator))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        commands: Vec<f64>,
        pilot: PilotArgs,
        regulator: Option<PilotArgs>,
        roll: bool,
        rate: bool,
        accel: bool,
        half_dt_s: f64,
        delay_frames: usize,
        async_fracs: Vec<f64>,
        compensator: Option<Py<PyFilter>>,
        inputs: Option<Vec<usize>>,
        y0_other: f64,
        trim_aileron: f64,
        trim_elevator: f64,
    ) -> PyResult<Self> {
        use crate::piloted_loop::{Observer, PilotedLoop, VisualDelay};
        if let Some(f) = &compensator {
            let f = f.bind(py).borrow();
            let (nc, no, ni) = (f.inner.channels(), f.inner.n_outputs(), f.inner.inputs().len());
            if nc != 1 || no != 1 {
                return Err(PyValueError::new_err(format!(
                    "compensator: needs one channel and one output, the filter has {nc} and {no}"
                )));
            }
            if inputs.as_ref().map(|v| v.len()) != Some(ni) {
                return Err(PyValueError::new_err(format!("inputs: the compensator takes {ni} input(s), got {inputs:?}")));
            }
        } else if inputs.is_some() {
            return Err(PyValueError::new_err("inputs: given without a compensator"));
        }
        let observer = Observer::new(roll, rate, accel, half_dt_s).map_err(to_py)?;
        let visual = VisualDelay::new(delay_frames, &async_fracs).map_err(to_py)?;
        let reg = match &regulator {
            Some(r) => Some(pilot_stage(r)?),
            None => None,
        };
        let inner = PilotedLoop::new(
            observer,
            inputs.as_deref(),
            visual,
            pilot_stage(&pilot)?,
            reg,
            &commands,
            y0_other,
            trim_aileron,
            trim_elevator,
        )
        .map_err(to_py)?;
        Ok(PyPilotedLoop { inner, filter: compensator })
    }

    /// One frame from the 8 property values read at its start; returns the
    /// surface commands `(aileron, elevator)`.
    fn step(&mut self, py: Python<'_>, raw: [f64; 8]) -> PyResult<(f64, f64)> {
        let mut f = match &self.filter {
            Some(f) => Some(f.bind(py).try_borrow_mut()?),
            None => None,
        };
        self.inner.step(&raw, f.as_deref_mut().map(|f| &mut f.inner)).map_err(to_py)
    }

    /// The remaining frames: per frame, the 8 `reads` (callables returning the
    /// property values in the order of `step`), `set_aileron(a)`,
    /// `set_elevator(e)` and `substeps` calls of `advance()` (JSBSim's
    /// `fdm.run`). An exception of a callable stops the run and is raised;
    /// Ctrl-C is checked every 256 frames.
    fn run(
        &mut self,
        py: Python<'_>,
        reads: Vec<PyObject>,
        set_aileron: PyObject,
        set_elevator: PyObject,
        advance: PyObject,
        substeps: usize,
    ) -> PyResult<()> {
        if reads.len() != crate::piloted_loop::RAW_PER_FRAME {
            return Err(PyValueError::new_err(format!("reads: needs 8 callables, got {}", reads.len())));
        }
        let reads: Vec<Bound<'_, PyAny>> = reads.into_iter().map(|r| r.into_bound(py)).collect();
        let (set_a, set_e, adv) = (set_aileron.bind(py), set_elevator.bind(py), advance.bind(py));
        let mut f = match &self.filter {
            Some(f) => Some(f.bind(py).try_borrow_mut()?),
            None => None,
        };
        let mut raw = [0.0; crate::piloted_loop::RAW_PER_FRAME];
        while self.inner.frames_done() < self.inner.frames() {
            for (v, g) in raw.iter_mut().zip(&reads) {
                *v = g.call0()?.extract::<f64>()?;
            }
            let (a, e) = self.inner.step(&raw, f.as_deref_mut().map(|f| &mut f.inner)).map_err(to_py)?;
            set_a.call1((a,))?;
            set_e.call1((e,))?;
            for _ in 0..substeps {
                adv.call0()?;
            }
            if self.inner.frames_done().is_multiple_of(256) {
                py.check_signals()?;
            }
        }
        Ok(())
    }

    /// Copies of the logs: `(raw, y_visual, u, u_applied, u_other)`, raw with
    /// 8 values per frame (frames not done yet are 0).
    #[allow(clippy::type_complexity)]
    fn logs<'py>(
        &self,
        py: Python<'py>,
    ) -> (
        Bound<'py, numpy::PyArray1<f64>>,
        Bound<'py, numpy::PyArray1<f64>>,
        Bound<'py, numpy::PyArray1<f64>>,
        Bound<'py, numpy::PyArray1<f64>>,
        Bound<'py, numpy::PyArray1<f64>>,
    ) {
        let l = self.inner.logs();
        let a = |v: &[f64]| numpy::PyArray1::from_slice(py, v);
        (a(&l.raw), a(&l.y_visual), a(&l.u), a(&l.u_applied), a(&l.u_other))
    }

    /// Frames in the run.
    #[getter]
    fn frames(&self) -> usize {
        self.inner.frames()
    }

    /// Frames done.
    #[getter]
    fn frames_done(&self) -> usize {
        self.inner.frames_done()
    }
}

pub(crate) fn register_piloted_loop(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyPilotedLoop>()
}
