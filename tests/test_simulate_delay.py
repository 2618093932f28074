"""`delaycomp simulate --delay-ms`: a delay longer than half the run is refused (exit 2,
one line), one beyond a plausible visual transport delay is flown with a warning
(cli/_delays.check_loop_delay)."""

import json

from delaycomp.cli import main
from delaycomp.cli._delays import MAX_LOOP_DELAY_SHARE, PLAUSIBLE_VISUAL_DELAY_MS


def _simulate(tmp_path, *args):
    return main(["simulate", "--aircraft", "eq-2.11", "--pilot", "report", "--jobs", "1", "-o",
                 str(tmp_path / "runs"), "--json", *args])


def test_a_delay_over_half_the_run_is_refused(tmp_path, capsys):
    # 8 s = 480 frames at 60 Hz; 5000 ms = 300 frames > 240
    assert _simulate(tmp_path, "--delay-ms", "5000", "--duration-s", "8") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0]
    assert "--delay-ms 5000: the delay (300 frames) is more than half of the 8-s run (480 frames)" in err[0]
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())
    # exactly half is still flown (the limit is the share, not a round number)
    assert MAX_LOOP_DELAY_SHARE == 0.5
    assert _simulate(tmp_path, "--delay-ms", "1000", "--duration-s", "2", "-o", str(tmp_path / "half")) == 0
    capsys.readouterr()


def test_an_implausible_delay_is_flown_with_a_warning(tmp_path, capsys):
    assert _simulate(tmp_path, "--delay-ms", "600", "--duration-s", "3") == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["delay_frames"] == 36
    warn = [line for line in cap.err.splitlines() if "warning" in line]
    assert len(warn) == 1 and "--delay-ms 600: longer than any plausible visual transport delay" in warn[0]


def test_a_plausible_delay_draws_no_warning(tmp_path, capsys):
    # the threshold itself is plausible: 30 frames of 1/60 s = 500 ms
    assert PLAUSIBLE_VISUAL_DELAY_MS == 500.0
    assert _simulate(tmp_path, "--delay-ms", "500", "--duration-s", "3") == 0
    assert "warning" not in capsys.readouterr().err
