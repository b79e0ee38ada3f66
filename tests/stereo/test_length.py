"""Length-measurement errors (VDI/VDE 2634-1 style) and the rigid alignment."""

import numpy as np
import pytest
from scipy.spatial.transform import RigidTransform, Rotation

from metro.errors import DegenerateInputError, InputError
from metro.stereo.length import align_rigid, length_errors, mpe_mm, parse_mpe


@pytest.fixture
def points():
    rng = np.random.default_rng(1)
    return [f"P{i}" for i in range(20)], rng.uniform(0, 300, (20, 3))


def test_exact_points_have_zero_length_error(points):
    ids, ref = points
    T = RigidTransform.from_components([10.0, -5.0, 3.0], Rotation.from_rotvec([0.1, 0.2, -0.3]))
    e = length_errors(ids, T.apply(ref), ref, mpe=(0.01, 10000))
    assert len(e.pairs) == 190 and np.max(np.abs(e.error_mm)) < 1e-12
    assert e.verdict == "pass"  # lengths do not see a rigid motion


def test_scale_error_is_proportional_to_length(points):
    ids, ref = points
    e = length_errors(ids, ref * (1 + 1e-4), ref)
    np.testing.assert_allclose(e.error_mm, 1e-4 * e.length_mm, rtol=1e-9)
    # Negative twin: a scale error of 1e-4 exceeds MPE = 0.005 mm + L/20000 for long pairs.
    judged = length_errors(ids, ref * (1 + 1e-4), ref, mpe=(0.005, 20000))
    assert judged.verdict == "fail"
    assert all(e.length_mm[list(e.pairs).index(p)] > 100 for p in judged.failing_pairs)


def test_given_pairs_and_dict(points):
    ids, ref = points
    meas = ref.copy()
    meas[1] += [0.3, 0, 0]
    e = length_errors(ids, meas, ref, pairs=[("P0", "P1"), ("P2", "P3")], mpe=(0.05, 1000))
    d = e.to_dict()
    assert d["summary"]["n_pairs"] == 2 and d["pairs"][1]["error_mm"] == pytest.approx(
        0.0, abs=1e-12
    )
    assert d["mpe"] == {"A_mm": 0.05, "K": 1000}
    L = np.linalg.norm(ref[0] - ref[1])
    assert d["pairs"][0]["mpe_mm"] == pytest.approx(0.05 + L / 1000)


def test_mpe_parsing():
    assert parse_mpe("0.05,1000") == (0.05, 1000.0)
    assert mpe_mm(np.array([500.0]), 0.02, 1000)[0] == pytest.approx(0.52)
    for bad in ("0.05", "a,b", "0.05,0", "-1,100"):
        with pytest.raises(InputError, match="MPE"):
            parse_mpe(bad)


def test_bad_pairs_rejected(points):
    ids, ref = points
    with pytest.raises(InputError, match="'Q9' is not among"):
        length_errors(ids, ref, ref, pairs=[("P0", "Q9")])
    with pytest.raises(DegenerateInputError, match="no point pair"):
        length_errors(ids, ref, ref, min_length_mm=1e6)


def test_rigid_alignment_recovers_the_motion(points):
    _, ref = points
    T = RigidTransform.from_components([10.0, -5.0, 3.0], Rotation.from_rotvec([0.1, 0.2, -0.3]))
    T_est, aligned = align_rigid(T.apply(ref), ref)
    np.testing.assert_allclose(aligned, ref, atol=1e-10)
    np.testing.assert_allclose(T_est.as_matrix(), T.inv().as_matrix(), atol=1e-12)
    with pytest.raises(DegenerateInputError, match="not on one line"):
        align_rigid(np.outer(np.arange(5.0), [1, 2, 3]), np.outer(np.arange(5.0), [1, 2, 3]))
