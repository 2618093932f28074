"""McFarland sinusoidal tuning, Eqs. (3.14)-(3.16), against the report and a direct solve."""

import numpy as np
import pytest

from delaycomp.errors import DesignError
from delaycomp.mcfarland import sinusoidal_tuning, solve_boundary_conditions


@pytest.mark.parametrize(
    "td, b",
    [(0.200, (2.9979, -5.5197, 2.7219)), (0.192, (2.8613, -5.2342, 2.5650))],
)
def test_reproduces_sec_3_2_and_table_4_1(td, b):
    d = sinusoidal_tuning(td, 0.016, 6 * np.pi)
    np.testing.assert_allclose(d.b, b, atol=5e-5)


@pytest.mark.parametrize("td", [0.048, 0.1, 0.2, 0.288, 0.5])
@pytest.mark.parametrize("T, w0", [(0.016, 6 * np.pi), (1 / 60, 10.0), (0.01, 40.0)])
def test_closed_forms_equal_direct_solve_of_boundary_conditions(td, T, w0):
    d = sinusoidal_tuning(td, T, w0)
    np.testing.assert_allclose(d.b, solve_boundary_conditions(td, T, w0), rtol=1e-10, atol=1e-12)
    assert sum(d.b) == pytest.approx(td, abs=1e-12)  # Eq. (3.12)


def test_band_edge_condition_holds():
    # Eq. (3.13) equals ideal integration 1/(j w0) at w0.
    td, T, w0 = 0.2, 0.016, 6 * np.pi
    b = np.array(sinusoidal_tuning(td, T, w0).b)
    z = np.exp(1j * w0 * T)
    y_over_v = z ** (-td / T) * (T / 2 * (1 + 1 / z) / (1 - 1 / z) + b @ z ** -np.arange(3.0))
    assert y_over_v == pytest.approx(1 / (1j * w0), abs=1e-12)


def test_signs_alternate_as_the_report_says():
    for td in (0.05, 0.2, 0.4):
        b0, b1, b2 = sinusoidal_tuning(td, 0.016).b
        assert b0 > 0 > b1 and b2 > 0 and abs(b1) == max(abs(b0), abs(b1), abs(b2))


@pytest.mark.parametrize(
    "args, name",
    [((0.0, 0.016), "delay_s"), ((0.2, -1), "frame_s"), ((0.2, 0.016, 200.0), "w0"), ((0.2, 0.016, -1.0), "w0")],
)
def test_bad_parameters(args, name):
    with pytest.raises(DesignError, match=name):
        sinusoidal_tuning(*args)
