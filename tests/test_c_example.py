"""The C example's coefficients are the design it says it is (c/example.c, README)."""

import re
from pathlib import Path

import numpy as np
import pytest

from delaycomp.mcfarland import sinusoidal_tuning

ROOT = Path(__file__).resolve().parents[1]


def _stated(text):
    """(t_d s, T s) from the example's ``--delay-s X --frame-s Y`` comment."""
    m = re.search(r"--delay-s\s+([0-9.]+)\s+--frame-s\s+([0-9.]+)", text)
    assert m, "the example no longer states the design command"
    return float(m.group(1)), float(m.group(2))


def _b(text):
    m = re.search(r'\\"b\\":\[([^\]]+)\]', text)
    assert m, "no McFarland design string in the example"
    return np.array([float(x) for x in m.group(1).split(",")])


def test_example_coefficients_match_its_stated_delay():
    text = (ROOT / "c" / "example.c").read_text()
    delay_s, frame_s = _stated(text)
    b = _b(text)
    want = np.asarray(sinusoidal_tuning(delay_s, frame_s).b)
    # printed to 4 decimals
    np.testing.assert_allclose(b, want, atol=5e-5, rtol=0)
    # the predictor's sum rule (Eq. (3.12)): the taps sum to t_d, which the example's
    # printed comparison sin(t + t_d) and its loop step use too
    assert abs(b.sum() - delay_s) < 2e-4
    assert f"sin(t + {delay_s:g})" in text and f"k * {frame_s:g}" in text


def test_readme_c_snippet_is_the_same_design():
    readme = (ROOT / "README.md").read_text()
    snippet = readme.split("## C in ten lines", 1)[1].split("```", 2)[1]
    b = _b(snippet)
    np.testing.assert_allclose(b, sinusoidal_tuning(0.192, 0.016).b, atol=5e-5, rtol=0)


@pytest.mark.parametrize("delay_s, frame_s", [(0.2, 1 / 60), (0.192, 1 / 60)])
def test_a_wrong_stated_delay_would_be_caught(delay_s, frame_s):
    # the check above can fail: the comment's old claim (200 ms at 60 Hz) is not this design
    text = (ROOT / "c" / "example.c").read_text()
    assert not np.allclose(_b(text), sinusoidal_tuning(delay_s, frame_s).b, atol=5e-5)
