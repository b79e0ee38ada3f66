"""Coverage of U (95 %), its rounding (GUM 7.2.6), and measurement capability U/T (issue 8)."""

import numpy as np
import pytest

from metro.metrology.decision import capability
from metro.metrology.expression import decimals_for, format_like, format_uncertainty
from metro.metrology.uncertainty import coverage_factor, coverage_probability


@pytest.mark.parametrize("dimension", [1, 2, 3])
def test_coverage_factor_covers_95_percent(dimension):
    """Draw isotropic Gaussian errors: the region of radius k sigma holds 95 % of them."""
    rng = np.random.default_rng(0)
    radius = np.linalg.norm(rng.normal(size=(400_000, dimension)), axis=1)
    inside = np.mean(radius <= coverage_factor(dimension))
    assert inside == pytest.approx(0.95, abs=0.002)  # binomial std 0.0003


@pytest.mark.parametrize(("dimension", "expected"), [(2, 0.865), (3, 0.739)])
def test_twin_k2_covers_less_than_95_percent_of_a_region(dimension, expected):
    rng = np.random.default_rng(1)
    radius = np.linalg.norm(rng.normal(size=(400_000, dimension)), axis=1)
    assert np.mean(radius <= 2.0) == pytest.approx(expected, abs=0.002)
    assert coverage_probability(2.0, dimension) == pytest.approx(expected, abs=0.0005)


def test_coverage_factor_refuses_bad_input():
    from metro.errors import InputError

    with pytest.raises(InputError, match="1, 2 or 3 axes"):
        coverage_factor(4)
    with pytest.raises(InputError, match="in \\(0, 1\\)"):
        coverage_factor(2, 1.0)


@pytest.mark.parametrize(
    ("U", "text", "value", "rounded"),
    [
        (0.04776, "0.048", 0.45000460, "0.450"),
        (0.5342, "0.53", 0.45000460, "0.45"),
        (0.0996, "0.10", 0.0712, "0.07"),
        (1.0003, "1.0", 12.345, "12.3"),
    ],
)
def test_u_has_two_significant_digits_and_values_follow(U, text, value, rounded):
    assert format_uncertainty(U) == text
    assert format_like(value, U) == rounded
    assert decimals_for(U) == len(text.split(".")[1])


def test_capability_adequate_marginal_inadequate():
    ok = capability("2-D points", [0.02, 0.05], 0.1, [0.03, 0.03], rule="guard-banded")
    assert ok["status"] == "adequate" and ok["findings"] == [] and ok["risk"] is None
    marginal = capability("2-D points", [0.02, 0.05], 0.1, [0.03, 0.06], rule="guard-banded")
    assert marginal["status"] == "marginal" and marginal["U_over_T"] == pytest.approx(0.6)
    assert "marginal" in marginal["findings"][0]["message"]
    none = capability("2-D points", [0.02, 0.05], 0.1, [0.12, 0.03], rule="guard-banded")
    assert none["status"] == "inadequate"
    message = none["findings"][0]["message"]
    assert "no point can be accepted under the guard-banded rule" in message
    assert "more control points" in message and "less image noise" in message


def test_capability_limit_is_configurable():
    c = capability("2-D points", [0.02], 0.1, [0.06], limit=0.7)
    assert c["status"] == "adequate" and c["limit"] == 0.7


def test_simple_acceptance_states_its_risk():
    # T = 0.1, U = 0.03: points with 0.07 < |d| <= 0.1 pass but could be out.
    c = capability("2-D points", [0.02, 0.08, 0.095, 0.12], 0.1, 0.03, rule="simple")
    assert c["at_risk"] == 2
    assert c["risk"].startswith("simple acceptance takes the risk: 2 of 3 accepted point(s)")


def test_capability_per_point_tolerance_for_lengths():
    """Lengths: each pair has its own MPE; U/T is the worst pair's U / MPE(L)."""
    c = capability("lengths", [0.05, 0.1], np.array([0.2, 0.4]), [0.05, 0.2], items="pair(s)")
    assert c["U_over_T"] == pytest.approx(0.5)
