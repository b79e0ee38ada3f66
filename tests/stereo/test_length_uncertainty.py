"""Length errors with their uncertainty, judged guard-banded against the MPE (issue 8.7)."""

import numpy as np
import pytest

from metro.errors import InputError
from metro.stereo.length import length_errors, length_uncertainty_mm

REF = np.array([[0.0, 0.0, 0.0], [100.0, 0.0, 0.0], [0.0, 200.0, 0.0]])


def test_length_uncertainty_from_trials_and_cmm():
    rng = np.random.default_rng(0)
    sigma = 0.01
    samples = REF + rng.normal(0.0, sigma, (20_000, 3, 3))  # independent end points
    cmm = np.array([[0.003, 0.0, 0.0], [0.004, 0.0, 0.0], [0.0, 0.0, 0.0]])
    U = length_uncertainty_mm([(0, 1), (0, 2)], samples, REF, cmm, k=1.96)
    # Pair (0, 1) along x: 2 sigma^2 from the trials, 0.003^2 + 0.004^2 from the CMM.
    expected_01 = 1.96 * np.sqrt(2 * sigma**2 + 0.003**2 + 0.004**2)
    # Pair (0, 2) along y: the CMM's x uncertainty does not change its length.
    expected_02 = 1.96 * np.sqrt(2 * sigma**2)
    np.testing.assert_allclose(U, [expected_01, expected_02], rtol=0.02)


def test_length_uncertainty_needs_trials():
    with pytest.raises(InputError, match="trials >= 2"):
        length_uncertainty_mm([(0, 1)], REF[None], REF)


def test_guard_banded_lengths_take_their_u_into_account():
    # MPE = 0.1 + L/1000: 0.2 mm at L = 100, 0.3 mm at L = 200, 0.3236 mm at L = 223.6.
    measured = REF + np.array([[0, 0, 0], [0.18, 0, 0], [0, 0.45, 0]])
    pairs = [("a", "b"), ("a", "c")]
    U = np.array([0.05, 0.1])
    simple = length_errors(
        "abc", measured, REF, pairs=pairs, mpe=(0.1, 1000), rule="simple", expanded_uncertainty_mm=U
    )
    guard = length_errors(
        "abc",
        measured,
        REF,
        pairs=pairs,
        mpe=(0.1, 1000),
        rule="guard-banded",
        expanded_uncertainty_mm=U,
    )
    # dL = 0.18 of 0.2 (within, but within U of it): simple pass, guard-banded conditional pass;
    # dL = 0.45 of 0.3, U = 0.1: beyond MPE + U, fail either way.
    assert simple.decisions == ("pass", "fail") and simple.verdict == "fail"
    assert guard.decisions == ("conditional pass", "fail")
    d = guard.to_dict()
    assert d["rule"] == "guard-banded" and d["pairs"][0]["U_mm"] == 0.05
    assert d["pairs"][0]["decision"] == "conditional pass"


def test_twin_guard_banded_lengths_without_u_are_refused():
    with pytest.raises(InputError, match="needs the expanded uncertainty"):
        length_errors("abc", REF, REF, mpe=(0.1, 1000), rule="guard-banded")
