"""Closed-loop experiments: piloted runs at added visual delays with each compensator,
and their metrics (tracking RMSE, stick PSD, crossover and phase margin from data)."""

from __future__ import annotations

import functools
import math
import os
from dataclasses import asdict, dataclass, field

import numpy as np

from .. import catalog as _catalog
from .._validate import nonnegative, positive
from ..errors import DesignError
from ..mcfarland import sinusoidal_filter
from .aircraft import AIRCRAFT, JSBSimAircraft
from .loop import VisualPath, fly
# lti_aircraft and pilot (python-control, scipy.signal) are imported where used: the
# command line reads COMPENSATORS from here without them
from .tasks import make_task

__all__ = [
    "SimSetup",
    "Prepared",
    "prepare",
    "simulate",
    "make_compensator",
    "LoopMetrics",
    "loop_metrics",
    "open_loop_response",
    "forcing_bins",
    "ExperimentResult",
    "run_experiment",
    "record_runs",
    "write_reference_model",
    "COMPENSATORS",
    "DEFAULT_BAND_HZ",
]

#: Compensator names of the closed-loop experiments (those of
#: :mod:`delaycomp.predictors`, whose factories build them, plus ``state-space`` with
#: the aircraft's linear model as reference).
COMPENSATORS = _catalog.SIM_COMPENSATORS

#: The band of Sec. 2.3 (Cardullo, Telban and Guo): time delay raised the integrated
#: stick PSD in [0.17, 0.4] Hz.
DEFAULT_BAND_HZ = (0.17, 0.4)

#: Welch segment for the stick PSD: 1024 frames (17 s at 60 Hz, 0.06 Hz resolution).
PSD_NPERSEG = 1024


@dataclass(frozen=True)
class SimSetup:
    """What is flown and by whom.

    Attributes
    ----------
    aircraft : str
        A name of :data:`delaycomp.sim.aircraft.AIRCRAFT` (JSBSim) or ``'eq-2.11'`` (the
        report's linear roll model, Eq. (2.11)).
    frame_s : float
        Frame T (default 1/60 s).
    substeps : int
        JSBSim steps per frame (default 2: JSBSim at 120 Hz).
    pilot : {'crossover', 'report'}
        McRuer's crossover pilot adapted to the aircraft (:func:`tune_crossover`), or the
        report's Eq. (2.10) (gain 1 on Eq. (2.11); on JSBSim its gain is scaled to cross
        over at ``wc_rad_s``).
    wc_rad_s : float
        Crossover frequency of the task axis (2.2 rad/s ~ Table 2.1's 2.19).
    pilot_delay_s, neuromuscular_s : float
        The crossover pilot's tau_e and T_N.
    remnant_ratio : float
        Remnant power / control power (0.1 = -10 dB).
    regulator_wc_rad_s : float
        Crossover of the other axis's regulator.
    """

    aircraft: str = "737"
    frame_s: float = 1.0 / 60.0
    substeps: int = 2
    pilot: str = "crossover"
    wc_rad_s: float = 2.2
    pilot_delay_s: float = 0.2
    neuromuscular_s: float = 0.1
    remnant_ratio: float = 0.1
    regulator_wc_rad_s: float = 1.5

    def __post_init__(self):
        positive("frame_s", self.frame_s)
        positive("wc_rad_s", self.wc_rad_s)
        nonnegative("pilot_delay_s", self.pilot_delay_s)
        nonnegative("remnant_ratio", self.remnant_ratio)
        if self.pilot not in ("crossover", "report", "ocm", "crossover-adaptive"):
            raise DesignError(f"pilot must be 'crossover', 'report', 'ocm' or 'crossover-adaptive', got {self.pilot!r}")
        if self.aircraft != "eq-2.11" and self.aircraft.lower() not in AIRCRAFT:
            raise DesignError(f"aircraft must be one of {', '.join(list(AIRCRAFT) + ['eq-2.11'])}; got {self.aircraft!r}")

    @property
    def is_lti(self):
        return self.aircraft == "eq-2.11"

    def aircraft_model(self, seed=0, turbulence=None):
        """A fresh (not started) aircraft for this setup."""
        if self.is_lti:
            from .lti_aircraft import eq_2_11

            return eq_2_11(self.frame_s)
        return JSBSimAircraft(self.aircraft, frame_s=self.frame_s, substeps=self.substeps, turbulence=turbulence,
                              seed=int(seed))


@dataclass(frozen=True)
class Prepared:
    """A setup with its aircraft linearized and its pilots tuned (computed once).

    Attributes
    ----------
    setup : SimSetup
    plant : dict
        Axis -> (num, den) of the reference model ``y/u`` (rad per control unit): for
        JSBSim the 4th-order reduction of ``jsbsim.FGLinearization`` at the trim
        (:meth:`JSBSimAircraft.linear_model`), for ``eq-2.11`` Eq. (2.11) in rad.
    response_wc : dict
        ``'<axis>@<w>'`` -> the plant's response at a crossover frequency w (complex).
    pilot_params : dict
        Axis -> keyword arguments of the pilot factory.
    """

    setup: SimSetup
    plant: dict
    response_wc: dict
    pilot_params: dict
    identification: dict = field(default_factory=dict)

    def pilot(self, axis, rng=None, remnant=True):
        """The pilot of ``axis`` (task pilot with remnant, or the regulator without)."""
        from .pilot import crossover_pilot, report_pilot

        s = self.setup
        p = dict(self.pilot_params[axis])
        rem = {"remnant_ratio": s.remnant_ratio if remnant else 0.0, "rng": rng}
        if p.pop("kind") == "report":
            return report_pilot(s.frame_s, gain=p["gain"], **rem)
        return crossover_pilot(s.frame_s, **p, **rem)

    def reference_model(self, axis):
        """``control.TransferFunction`` of the axis's reference model."""
        import control

        num, den = self.plant[axis]
        return control.tf(num, den)


def prepare(setup=None):
    """Linearize the aircraft's axes and tune the pilots (about 0.1 s for JSBSim).

    The crossover pilot adapts (McRuer's crossover model, :func:`tune_crossover`) to the
    plant's response at ``wc_rad_s`` (task axes) or ``regulator_wc_rad_s`` (the other
    axis's regulator); the plant is the trimmed aircraft's linearization
    (:meth:`JSBSimAircraft.linear_model`), which also serves as the state-space
    predictor's reference model. (:func:`delaycomp.sim.loop.identify_axis` measures the
    same response by an open-loop multisine; the two agree within 1 % at 2.2 rad/s.)
    """
    setup = setup or SimSetup()
    plant, resp, params, ident = {}, {}, {}, {}
    import control

    from .pilot import tune_crossover

    if setup.is_lti:
        ac = setup.aircraft_model()
        d = ac.describe()
        g = control.tf(d["num"], d["den"]) * ac.output_scale
        num = (np.asarray(g.num[0][0], dtype=float)).tolist()
        den = (np.asarray(g.den[0][0], dtype=float)).tolist()
        plant["roll"] = (num, den)
        for axis, wc in (("roll", setup.wc_rad_s),):
            resp[axis] = complex(control.evalfr(g, 1j * wc))
        if setup.pilot == "report":
            params["roll"] = {"kind": "report", "gain": 1.0}
        else:
            t = tune_crossover(resp["roll"], setup.wc_rad_s, setup.pilot_delay_s, setup.neuromuscular_s)
            params["roll"] = _xo(t, setup)
        # The linear model has no pitch axis: a null regulator keeps the loop uniform.
        params["pitch"] = {"kind": "crossover", "gain": 0.0, "lead_s": 0.0, "lag_s": 0.0,
                           "delay_s": 0.0, "neuromuscular_s": 0.0}
        plant["pitch"] = ([0.0], [1.0])
        return Prepared(setup, plant, resp, params, ident)
    for axis in ("roll", "pitch"):
        num, den, full = setup.aircraft_model().start().linear_model(axis, full=True)
        plant[axis] = (num, den)
        ident[axis] = {"method": "jsbsim.FGLinearization at the trim, balanced truncation to order 4",
                       "num": num, "den": den}
        # The pilot adapts to the full linear model's response (the 4th-order reduction
        # is poor for some aircraft's pitch axis); the reduction is the reference model.
        for task_wc in (setup.wc_rad_s, setup.regulator_wc_rad_s):
            resp[(axis, task_wc)] = complex(full(task_wc)[0])
    for axis in ("roll", "pitch"):
        # The task pilot of either axis (which one is the task depends on the task).
        t = tune_crossover(resp[(axis, setup.wc_rad_s)], setup.wc_rad_s, setup.pilot_delay_s, setup.neuromuscular_s)
        if setup.pilot == "report":
            from .pilot import report_pilot as _rp

            hp = _rp(setup.frame_s).frequency_response(setup.wc_rad_s)
            params[axis] = {"kind": "report", "gain": float(1.0 / abs(hp * resp[(axis, setup.wc_rad_s)]))}
        else:
            params[axis] = _xo(t, setup)
        r = tune_crossover(resp[(axis, setup.regulator_wc_rad_s)], setup.regulator_wc_rad_s,
                           setup.pilot_delay_s, setup.neuromuscular_s)
        params[axis + "-regulator"] = _xo(r, setup)
    resp = {f"{a}@{w:g}": complex(v) for (a, w), v in resp.items()}
    return Prepared(setup, plant, resp, params, ident)


def _xo(t, setup):
    return {"kind": "crossover", "gain": t.gain, "lead_s": t.lead_s, "lag_s": t.lag_s,
            "delay_s": setup.pilot_delay_s, "neuromuscular_s": setup.neuromuscular_s}


def make_compensator(name, frame_s, delay_frames, reference_model=None, delay_s=None):
    """The runtime compensator ``name`` for a visual delay of ``delay_frames`` frames.

    ``none`` (or a zero delay) gives None. The velocity predictors come from
    :func:`delaycomp.predictors.make` (McFarland with w0 = 6 pi rad/s, spike reduction
    mu = 2.5, the adaptive algorithms with their defaults); ``state-space`` is
    :func:`delaycomp.statespace.reference_model_predictor` on ``reference_model`` (the
    aircraft's linear ``y/u``), coefficient form. ``delay_s`` (default
    ``delay_frames * frame_s``) is the prediction time of McFarland, the extrapolator and
    the state-space predictor (e.g. including a mean asynchronous delay).
    """
    if name not in COMPENSATORS:
        raise DesignError(f"compensator must be one of {', '.join(COMPENSATORS)}; got {name!r}")
    td = float(delay_frames) * frame_s if delay_s is None else float(delay_s)
    if name == "none" or td <= 0:
        return None
    if name == "state-space":
        if reference_model is None:
            raise DesignError("compensator 'state-space' needs the aircraft's reference model")
        return _state_space_predictor(reference_model, td, frame_s).to_filter()
    from .. import filters, predictors

    if name == "mcfarland":
        return sinusoidal_filter(td, frame_s, w0_rad_s=predictors.MCFARLAND_W0_RAD_S)
    if name == "mcfarland-sr":
        return filters.SpikeReduction(sinusoidal_filter(td, frame_s, w0_rad_s=predictors.MCFARLAND_W0_RAD_S),
                                      mu=predictors.SPIKE_MU)
    if name == "extrapolator":
        return filters.Extrapolator(td)
    n = max(1, int(round(td / frame_s)))
    return predictors.make(name, frame_s, n)


def _state_space_predictor(reference_model, td, frame_s):
    """:func:`delaycomp.statespace.reference_model_predictor`, memoized for SISO transfer
    functions (the design runs expm, which wakes scipy's OpenBLAS worker thread into
    ~0.1 s of spinning on the shared cores; an experiment builds the same design for every
    seed). The predictor is immutable; each call of ``to_filter()`` gives a fresh filter."""
    import control

    if isinstance(reference_model, control.TransferFunction) and reference_model.ninputs == 1 \
            and reference_model.noutputs == 1 and reference_model.isctime():
        num = tuple(np.asarray(reference_model.num[0][0], dtype=float).tolist())
        den = tuple(np.asarray(reference_model.den[0][0], dtype=float).tolist())
        return _state_space_predictor_tf(num, den, float(td), float(frame_s))
    from ..statespace import reference_model_predictor

    return reference_model_predictor(reference_model, td, frame_s=frame_s)


@functools.lru_cache(maxsize=64)
def _state_space_predictor_tf(num, den, td, frame_s):
    import control

    from ..statespace import reference_model_predictor

    return reference_model_predictor(control.tf(list(num), list(den)), td, frame_s=frame_s)


def simulate(prepared, task, seed=0, delay_frames=0, compensator="none", async_delays_s=(), meta=None,
             native=None):
    """One piloted run of ``task`` (a :class:`Task` or a name).

    The seed drives the remnant (numpy ``default_rng(seed)``), JSBSim's turbulence
    (``simulation/randomseed``) and the task's random parameters, so one seed gives the
    same recording to the bit. ``native`` is :func:`delaycomp.sim.loop.fly`'s (None: the
    core's per-frame path where it applies).
    """
    if isinstance(task, str):
        task = make_task(task, seed=seed)
    s = prepared.setup
    axis = task.axis
    other = "pitch" if axis == "roll" else "roll"
    if s.is_lti and axis != "roll":
        raise DesignError("the linear aircraft 'eq-2.11' has only the roll axis")
    ac = s.aircraft_model(seed=seed, turbulence=task.turbulence)
    rng = np.random.default_rng([int(seed), 1])
    pilot = prepared.pilot(axis, rng=rng)
    reg = None if s.is_lti else prepared.pilot(other + "-regulator", remnant=False)
    pat = tuple(async_delays_s)
    mean_async = float(np.mean(pat)) if pat else 0.0
    if s.pilot in ("ocm", "crossover-adaptive"):  # pilots who adapt to this condition (sim/pilot_adaptive.py)
        from .pilot_adaptive import adaptive_pilot

        pilot = adaptive_pilot(prepared, axis, delay_frames * s.frame_s + mean_async, compensator, rng=rng)
    comp = make_compensator(compensator, s.frame_s, delay_frames, reference_model=prepared.reference_model(axis),
                            delay_s=delay_frames * s.frame_s + mean_async)
    vis = VisualPath(delay_frames, comp, pat, frame_s=s.frame_s)
    m = {"seed": int(seed), "compensator": compensator, "delay_ms": 1e3 * vis.mean_delay_s,
         "reference_model_num": prepared.plant[axis][0], "reference_model_den": prepared.plant[axis][1]}
    if meta:
        m.update(meta)
    return fly(ac, task, pilot, reg, vis, meta=m, native=native)


@dataclass(frozen=True)
class LoopMetrics:
    """Metrics of one closed-loop run over its measurement window.

    Attributes
    ----------
    rmse_deg : float
        RMS of ``command - y`` (the aircraft's, not the displayed, angle), deg.
    stick_rms : float
        RMS of the pilot's output (control units).
    band_power : float
        Stick PSD integrated over ``band_hz`` (units^2), Sec. 2.3.
    total_power : float
        Stick PSD integrated over all frequencies.
    peak_hz : float
        Frequency of the stick PSD's highest peak (DC excluded).
    crossover_rad_s, phase_margin_deg : float
        From the open-loop describing function at the forcing frequencies, by a
        crossover-model fit (:func:`_crossing`); NaN for a task without forcing.
    max_abs_u : float
        Largest |u| (saturation check: the aircraft clips the command at +-1 about trim).
    """

    rmse_deg: float
    stick_rms: float
    band_power: float
    total_power: float
    peak_hz: float
    crossover_rad_s: float
    phase_margin_deg: float
    max_abs_u: float


def forcing_bins(result):
    """DFT bins at the forcing frequencies over the measurement window (one whole forcing
    period): ``(w_rad_s, Y_v, E)`` for the displayed angle ``y_v`` and the perceived error
    ``e = r - y_v``; empty arrays for a task without forcing."""
    f = result.meta.get("forcing")
    if not f:
        return np.empty(0), np.empty(0, dtype=complex), np.empty(0, dtype=complex)
    w0 = result.window.start
    n_per = int(round(f["period_s"] / result.frame_s))
    if result.t.size - w0 < n_per:
        return np.empty(0), np.empty(0, dtype=complex), np.empty(0, dtype=complex)
    sl = slice(w0, w0 + n_per)
    yv = result.y_visual[sl]
    e = result.command[sl] - yv
    k = np.asarray(f["k"], dtype=int)
    return 2 * np.pi * k / f["period_s"], np.fft.rfft(yv)[k], np.fft.rfft(e)[k]


def open_loop_response(results):
    """The open-loop describing function ``L(j w_i) = Y_v(w_i) / E(w_i)`` at the forcing
    frequencies.

    With ``E = R - Y_v`` and the loop ``Y_v = L E`` (pilot, aircraft, compensator, delay)
    this holds at the forcing frequencies up to the remnant's share. Given several runs of
    the same forcing (a list), the bins are averaged over the runs before dividing: the
    forcing is identical and the remnant independent, so this is the instrumental-variable
    estimate ``S_rYv / S_rE`` with the remnant averaged out. Returns ``(w_rad_s, L)``.
    """
    if not isinstance(results, (list, tuple)):
        results = [results]
    bins = [forcing_bins(r) for r in results]
    bins = [b for b in bins if b[0].size]
    if not bins:
        return np.empty(0), np.empty(0, dtype=complex)
    w = bins[0][0]
    yv = np.mean([b[1] for b in bins], axis=0)
    e = np.mean([b[2] for b in bins], axis=0)
    return w, yv / e


#: Forcing frequencies used for the crossover estimate (rad/s): around crossover.
CROSSOVER_FIT_BAND_RAD_S = (1.5, 4.0)


def _crossing(w, L, band=CROSSOVER_FIT_BAND_RAD_S):
    """Crossover frequency and phase margin from the describing function ``L(j w_i)``.

    McRuer's crossover model ``L = w_c e^{-j w tau_e}/(j w)`` is fitted to the forcing
    frequencies in ``band``: ``log|L| = a + b log w`` by least squares (w_c where the line
    crosses 0), refitted on the bins within a factor 1.6 of that estimate, and the
    unwrapped phase ``angle L = c + d w`` by least squares on the same bins (the margin is
    ``180 deg + angle L(w_c)``). Against the exact loop of Eqs. (2.10)-(2.11) without
    remnant: w_c within 2 %, margin within 4 deg (tests/test_sim_loop.py). A fit over several frequencies rather than the first
    crossing between two of them, because each bin of one forcing period carries remnant
    noise (single-bin |L| scatters by 10-20 % at 300 ms). The default band holds the
    forcing's 1.73, 2.04, 2.67 and 3.61 rad/s components.
    """
    sel = (w >= band[0]) & (w <= band[1])
    if sel.sum() < 2:
        return math.nan, math.nan
    wc = _fit_wc(w[sel], L[sel])
    if not math.isfinite(wc):
        return math.nan, math.nan
    # Refit on the bins within a factor 1.6 of the first estimate (the loop is not a
    # straight line over the whole band), if at least two remain.
    near = sel & (w >= wc / 1.6) & (w <= wc * 1.6)
    if near.sum() >= 2:
        sel = near
        wc2 = _fit_wc(w[sel], L[sel])
        wc = wc2 if math.isfinite(wc2) else wc
    ww, LL = w[sel], L[sel]
    ph = np.unwrap(np.angle(LL))
    # Put the lowest-frequency point on the branch of an integrator (-90 deg +- 180).
    ph = ph - 2 * np.pi * np.round((ph[0] + np.pi / 2) / (2 * np.pi))
    d, c = np.polyfit(ww, ph, 1)
    return wc, 180.0 + math.degrees(c + d * wc)


def _fit_wc(w, L):
    b, a = np.polyfit(np.log(w), np.log(np.abs(L)), 1)
    return math.exp(-a / b) if b < 0 else math.nan


def loop_metrics(result, band_hz=DEFAULT_BAND_HZ):
    """:class:`LoopMetrics` of a :class:`SimResult` over its measurement window (the
    whole run if it is shorter than its lead-in)."""
    from ..metrics import band_power, peak_frequency, psd

    w = result.window
    if result.t.size - w.start < 16:
        # A run shorter than its lead-in: measure over the whole run.
        w = slice(0, result.t.size)
    e = result.command[w] - result.y[w]
    u = result.u[w]
    f, p = psd(u, result.frame_s, nperseg=PSD_NPERSEG)
    ww, L = open_loop_response(result)
    wc, pm = _crossing(ww, L)
    return LoopMetrics(
        rmse_deg=float(np.degrees(np.sqrt(np.mean(e**2)))),
        stick_rms=float(np.sqrt(np.mean(u**2))),
        band_power=band_power(f, p, band_hz),
        total_power=float(np.trapezoid(p, f)) if hasattr(np, "trapezoid") else float(np.trapz(p, f)),
        peak_hz=peak_frequency(f, p),
        crossover_rad_s=wc,
        phase_margin_deg=pm,
        max_abs_u=float(np.max(np.abs(result.u))),
    )


def _job(args):
    prepared, task_name, seed, delay_frames, comp, band_hz, keep, async_s = args
    r = simulate(prepared, task_name, seed=seed, delay_frames=delay_frames, compensator=comp,
                 async_delays_s=async_s)
    m = loop_metrics(r, band_hz)
    row = {"compensator": comp, "delay_frames": delay_frames,
           "delay_ms": delay_frames * prepared.setup.frame_s * 1e3, "seed": seed, **asdict(m)}
    return row, (r if keep else None), forcing_bins(r)


@dataclass(frozen=True)
class ExperimentResult:
    """A closed-loop comparison.

    Attributes
    ----------
    table : pandas.DataFrame
        Tidy: one row per (compensator, delay, seed) with the :class:`LoopMetrics` fields.
    setup : SimSetup
    task : str
    prepared : Prepared
    examples : dict
        (compensator, delay_frames) -> SimResult of the first seed (for figures).
    band_hz : (float, float)
    loop_response : dict
        (compensator, delay_frames) -> ``w_rad_s``, ``L`` (the describing function pooled
        over the seeds, :func:`open_loop_response`) and the ``crossover_rad_s`` and
        ``phase_margin_deg`` estimated from it.
    """

    table: object
    setup: SimSetup
    task: str
    prepared: Prepared
    examples: dict = field(default_factory=dict)
    band_hz: tuple = DEFAULT_BAND_HZ
    loop_response: dict = field(default_factory=dict)

    def summary(self):
        """Mean over seeds per (compensator, delay): RMSE, its ratio to the undelayed
        uncompensated run, stick PSD in the band, peak frequency; crossover and phase
        margin from the describing function pooled over the seeds."""
        t = self.table
        g = t.groupby(["compensator", "delay_ms"], sort=False).mean(numeric_only=True).reset_index()
        base = t[(t.compensator == "none") & (t.delay_frames == 0)].rmse_deg.mean()
        if not np.isfinite(base):
            base = t[t.delay_frames == 0].rmse_deg.mean()
        g["rmse_ratio"] = g.rmse_deg / base
        g["rmse_std_deg"] = t.groupby(["compensator", "delay_ms"], sort=False).rmse_deg.std(ddof=0).values
        if self.loop_response:
            # Crossover and margin from the describing function pooled over the seeds
            # (remnant averaged out), not the mean of the per-run estimates.
            key = list(zip(g.compensator, g.delay_frames.astype(int)))
            g["crossover_rad_s"] = [self.loop_response.get(k, {}).get("crossover_rad_s", np.nan) for k in key]
            g["phase_margin_deg"] = [self.loop_response.get(k, {}).get("phase_margin_deg", np.nan) for k in key]
        return g[["compensator", "delay_ms", "delay_frames", "rmse_deg", "rmse_std_deg", "rmse_ratio", "stick_rms",
                  "band_power", "peak_hz", "crossover_rad_s", "phase_margin_deg", "max_abs_u"]]

    def restored(self, delay_ms=200.0, tolerance=0.2):
        """Compensators whose mean RMSE at ``delay_ms`` is within ``tolerance`` of the
        undelayed uncompensated run's: dict name -> ratio."""
        s = self.summary()
        s = s[np.isclose(s.delay_ms, delay_ms, atol=0.5 * self.setup.frame_s * 1e3)]
        return {r.compensator: float(r.rmse_ratio) for r in s.itertuples() if r.rmse_ratio <= 1 + tolerance}

    def to_records(self):
        """The tidy table as a list of dicts (for ``--json``)."""
        return self.table.to_dict(orient="records")

    def to_pandas(self):
        """The tidy table (a copy)."""
        return self.table.copy()

    def to_html(self, title="Closed-loop comparison"):
        """An HTML section: summary table, the 20 % verdict at 200 ms and figures."""
        from .report import experiment_section

        return experiment_section(self, title)


def run_experiment(setup=None, task="roll-tracking", delays_ms=(0, 100, 200, 300),
                   compensators=("none", "mcfarland", "mcfarland-sr", "sa", "state-space"), seeds=(1, 2),
                   band_hz=DEFAULT_BAND_HZ, jobs=1, progress=None, prepared=None, async_delays_s=(), cluster=None):
    """Fly ``task`` at each added delay with each compensator and each seed.

    Delays in ms round to whole frames. At 0 ms every compensator is the identity, so the
    0 ms row is flown once (as ``none``) and copied to each compensator. The same seeds
    are used for every condition (common random numbers), so differences between
    compensators are not remnant noise.

    Parameters
    ----------
    setup : SimSetup
    task : str
    delays_ms, compensators, seeds : sequences
    band_hz : (float, float)
    jobs : int
        Worker processes (1 = in this process).
    progress : callable or None
        ``progress(done, total)`` after each run.
    cluster : str or distributed.Client, optional
        Fly the runs on Dask instead (``'local:N'``, ``'tcp://HOST:PORT'``, a
        Client or cluster object: :func:`delaycomp.backends.parse_cluster`);
        the table is the same bit for bit as the process pool's.
    prepared : Prepared, optional
        Reuse an identification.
    async_delays_s : sequence of float
        The asynchronous part of the visual delay (Eq. (2.13) pattern, see
        :class:`VisualPath`), added to every condition including 0 ms; compensators are
        designed for the whole mean delay.

    Returns
    -------
    ExperimentResult
    """
    import pandas as pd

    setup = setup or SimSetup()
    for c in compensators:
        if c not in COMPENSATORS:
            raise DesignError(f"compensator must be one of {', '.join(COMPENSATORS)}; got {c!r}")
    if not delays_ms:
        raise DesignError("delays_ms must not be empty")
    frames = []
    for d in delays_ms:
        nonnegative("delay_ms", d)
        frames.append(int(round(d / 1e3 / setup.frame_s)))
    prepared = prepared or prepare(setup)
    jobs_list = []
    pat = tuple(float(x) for x in async_delays_s)
    for n in dict.fromkeys(frames):
        # With an asynchronous part the 0 ms condition has a delay too: fly every compensator.
        for c in (["none"] if n == 0 and not pat else compensators):
            for i, sd in enumerate(seeds):
                jobs_list.append((prepared, task, int(sd), n, c, tuple(band_hz), i == 0, tuple(async_delays_s)))
    rows, examples, bins = [], {}, {}
    total = len(jobs_list)
    from ..backends import run_tasks
    from ..evaluate import _worker_init

    names = [f"{j[4]} at {j[3]} frames, seed {j[2]}" for j in jobs_list]
    results = [None] * total
    with run_tasks(_job, [(j,) for j in jobs_list], names, cluster=cluster, jobs=jobs,
                   initializer=_worker_init) as tasks:
        for k, (i, res) in enumerate(tasks):
            results[i] = res
            if progress:
                progress(k + 1, total)
    # in the order of jobs_list whatever the backend, so the pooled means are the same bit for bit
    for row, r, b in results:
        rows.append(row)
        bins.setdefault((row["compensator"], row["delay_frames"]), []).append(b)
        if r is not None:
            examples[(row["compensator"], row["delay_frames"])] = r
    # The undelayed run is the same for every compensator (all are the identity at 0).
    out = []
    for row in rows:
        if row["delay_frames"] == 0 and not pat:
            for c in compensators:
                out.append({**row, "compensator": c})
        else:
            out.append(row)
    table = pd.DataFrame(out)
    order = {c: i for i, c in enumerate(compensators)}
    table = table.sort_values(["compensator", "delay_frames", "seed"], key=lambda s: s.map(order) if s.name == "compensator" else s,
                              kind="stable").reset_index(drop=True)
    pooled = {}
    for (c, n), bl in bins.items():
        bl = [b for b in bl if b[0].size]
        if not bl:
            continue
        w = bl[0][0]
        L = np.mean([b[1] for b in bl], axis=0) / np.mean([b[2] for b in bl], axis=0)
        wc, pm = _crossing(w, L)
        for cc in (compensators if n == 0 and not pat else [c]):
            pooled[(cc, n)] = {"w_rad_s": w, "L": L, "crossover_rad_s": wc, "phase_margin_deg": pm}
    return ExperimentResult(table, setup, task, prepared, examples, tuple(band_hz), pooled)


def write_reference_model(prepared, axis, path):
    """Write the axis's linear ``y/u`` as a reference-model JSON file
    (:func:`delaycomp.refmodels.load` reads it); returns the path."""
    import json

    num, den = prepared.plant[axis]
    s = prepared.setup
    d = {"name": f"{s.aircraft}-{axis}-linear", "num": [float(x) for x in num], "den": [float(x) for x in den],
         "description": f"{axis} angle (rad) per control unit of JSBSim {s.aircraft} at its trim condition"
         if not s.is_lti else "Eq. (2.11), rad per stick unit",
         "source": "jsbsim.FGLinearization at the trim, balanced truncation to order 4 "
         "(delaycomp.sim.aircraft.JSBSimAircraft.linear_model)" if not s.is_lti else "Eq. (2.11)"}
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(d, fh, indent=1)
    return path


def _record_job(args):
    prepared, task_name, seed, delay_frames, comp, path, refpath, duration_s, events = args
    task = make_task(task_name, duration_s=duration_s, seed=seed, events=events)
    r = simulate(prepared, task, seed=seed, delay_frames=delay_frames, compensator=comp,
                 meta={"reference_model": refpath, "name": os.path.splitext(os.path.basename(path))[0]})
    from ..runs import write_run

    write_run(r.to_run(), path)
    m = loop_metrics(r)
    return {"file": path, "seed": seed, "rmse_deg": m.rmse_deg, "stick_rms": m.stick_rms, "peak_hz": m.peak_hz,
            "crossover_rad_s": m.crossover_rad_s, "phase_margin_deg": m.phase_margin_deg, "frames": int(r.t.size)}


def record_runs(prepared, task, seeds, out_dir, delay_frames=0, compensator="none", jobs=1, progress=None,
                duration_s=None, events=()):
    """Fly ``task`` once per seed and write each run as ``delaycomp-csv`` into ``out_dir``
    (``<aircraft>-<task>-seed<NN>.csv``), with the linear reference model beside them
    (``reference_model.json``, named in each run's metadata). ``duration_s`` overrides
    the task's duration; ``events`` are mid-run changes (:mod:`delaycomp.sim.events`),
    whose time each run's metadata carries (``change_time_s``).

    Returns
    -------
    list of dict
        Per run: ``file``, ``seed``, ``rmse_deg``, ``stick_rms``, ``peak_hz``, ...
    """
    os.makedirs(out_dir, exist_ok=True)
    s = prepared.setup
    axis = make_task(task).axis
    write_reference_model(prepared, axis, os.path.join(out_dir, "reference_model.json"))
    # Relative to the recording's folder (delaycomp.predictors resolves it there), so the
    # folder can be moved.
    refpath = "reference_model.json"
    args = [(prepared, task, int(sd), int(delay_frames), compensator,
             os.path.join(out_dir, f"{s.aircraft}-{task}-seed{int(sd):02d}.csv"), refpath, duration_s,
             tuple(events)) for sd in seeds]
    out = []
    if jobs > 1 and len(args) > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
        with ProcessPoolExecutor(max_workers=int(jobs), mp_context=ctx) as ex:
            for i, row in enumerate(ex.map(_record_job, args)):
                out.append(row)
                if progress:
                    progress(i + 1, len(args))
    else:
        for i, a in enumerate(args):
            out.append(_record_job(a))
            if progress:
                progress(i + 1, len(args))
    return out
