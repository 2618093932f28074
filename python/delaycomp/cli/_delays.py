"""Is a delay within what the recorded runs can score? One check for the commands
that score predictors on recordings (``evaluate``, ``tune``, ``coefficients``).

The metrics (Sec. 5.2) are taken after a warm-up of ``2 t_d + 1 s``
(:func:`delaycomp.evaluate.warmup_frames`) and compare the prediction with the
signal ``t_d`` later, so a run of length ``L`` scores a window of about
``L - 2 t_d - 1 s``. A delay that leaves no window (fewer than
:data:`MIN_WINDOW_FRAMES` frames) is an error; one that leaves a window shorter
than :data:`MIN_WINDOW_DELAYS` delays is scored but warned about: so few
independent horizons make E and the effective prediction noise, not a figure.
"""

import sys

from ._common import UsageError

__all__ = ["check_delays", "MIN_WINDOW_DELAYS", "MIN_WINDOW_FRAMES"]

#: Fewer frames than this after the warm-up: nothing to score (the evaluation's own limit).
MIN_WINDOW_FRAMES = 20
#: A scored window shorter than this many delays draws a warning.
MIN_WINDOW_DELAYS = 10


def check_delays(runs, delays, in_frames=False, warmup_s=None, command="evaluate", option="--delays-ms"):
    """UsageError for a delay no run can score; a warning (stderr, once per delay
    with a count of runs) for one past what the runs' length supports.

    Parameters
    ----------
    runs : list of delaycomp.runs.Run
    delays : list of float
        The delays as given on the command line: ms (snapped to whole frames of
        each run), or frames with ``in_frames``.
    in_frames : bool
    warmup_s : float, optional
        The warm-up, s (default ``2 t_d + 1 s``).
    command, option : str
        For the messages.
    """
    from ..evaluate import delay_frames_from_ms, warmup_frames

    for label in delays:
        short, thin = [], []
        for r in runs:
            n = int(label) if in_frames else delay_frames_from_ms(label, r.frame_s)
            window = r.n - warmup_frames(n, r.frame_s, warmup_s) - n
            if window < MIN_WINDOW_FRAMES:
                short.append(r)
            elif window < MIN_WINDOW_DELAYS * n:
                thin.append((r, window))
        if short:
            r = short[0]
            others = f" (and {len(short) - 1} more run(s))" if len(short) > 1 else ""
            raise UsageError(f"{option} {label:g}: {r.name} ({r.duration_s:.4g} s){others} is too short to score "
                             f"a delay of {n} frames: the warm-up (2 t_d + 1 s) and the delay leave fewer than "
                             f"{MIN_WINDOW_FRAMES} frames")
        if thin:
            r, window = min(thin, key=lambda x: x[1])
            print(f"delaycomp {command}: warning: {option} {label:g}: {len(thin)} of {len(runs)} run(s) leave a scored "
                  f"window shorter than {MIN_WINDOW_DELAYS} delays (shortest: {r.name}, {window * r.frame_s:.3g} s "
                  f"after the warm-up for a {n * r.frame_s:.3g}-s delay); the metrics there are unreliable",
                  file=sys.stderr)


#: A transport delay of the visual channel beyond this (ms) draws a warning from ``simulate``:
#: simulators' visual delays are 50-300 ms (the report's offline delays 96-282 ms, the VMS's
#: measured 90 ms), and at 400 ms the report's own roll loop (Eq. 2.10-2.11) is already
#: unstable (Fig. 2.4; its maximal tolerable delay is 344 ms, Sec. 2.2). Longer delays are
#: flown as asked, but are more likely a mistake (seconds typed as ms) than an experiment.
PLAUSIBLE_VISUAL_DELAY_MS = 500.0
#: ``simulate`` refuses a loop delay longer than this share of the run: the display would
#: show the pilot no response to his inputs for most of the run.
MAX_LOOP_DELAY_SHARE = 0.5


def check_loop_delay(delay_frames, frame_s, run_s, command="simulate", option="--delay-ms"):
    """UsageError for a visual delay in the loop that leaves less than half the run
    showing the pilot any response (:data:`MAX_LOOP_DELAY_SHARE`); a warning on
    stderr for one beyond :data:`PLAUSIBLE_VISUAL_DELAY_MS`.

    Parameters
    ----------
    delay_frames : int
        The delay after rounding to whole frames.
    frame_s : float
        The simulation frame, s.
    run_s : float
        The run's length, s.
    command, option : str
        For the messages.
    """
    delay_ms = delay_frames * frame_s * 1e3
    run_frames = int(round(run_s / frame_s))
    if delay_frames > MAX_LOOP_DELAY_SHARE * run_frames:
        raise UsageError(f"{option} {delay_ms:g}: the delay ({delay_frames} frames) is more than half of the "
                         f"{run_s:g}-s run ({run_frames} frames): the pilot would see no response to the inputs "
                         f"for most of it; give a shorter delay or a longer --duration-s")
    if round(delay_ms, 6) > PLAUSIBLE_VISUAL_DELAY_MS:  # 30 frames of 1/60 s are 500 ms, not 500 + 1e-13
        print(f"delaycomp {command}: warning: {option} {delay_ms:g}: longer than any plausible visual transport "
              f"delay (simulators have 50-300 ms; the report's roll loop is unstable from about 350 ms); "
              f"flown as asked", file=sys.stderr)
