import numpy as np
import pytest

from metro.errors import InputError
from metro.metrology.deviation import deviation_statistics, verify_points


def test_statistics_known_answer():
    ids = ["a", "b", "c", "d"]
    d = np.array([[0.1, 0.0], [-0.3, 0.4], [0.2, 0.0], [0.0, -0.1]])
    s = deviation_statistics(ids, d, n_worst=2)
    assert s["n"] == 4
    x = s["axes"]["x"]
    assert x["mean"] == pytest.approx(0.0)
    assert x["std"] == pytest.approx(np.std([0.1, -0.3, 0.2, 0.0], ddof=1))
    assert x["rms"] == pytest.approx(np.sqrt((0.01 + 0.09 + 0.04) / 4))
    assert (x["max_pos"], x["max_neg"]) == (pytest.approx(0.2), pytest.approx(-0.3))
    assert s["axes"]["y"]["max_neg"] == pytest.approx(-0.1)
    assert s["radial"]["max"] == pytest.approx(0.5)
    assert s["radial"]["p95"] == pytest.approx(np.percentile([0.1, 0.5, 0.2, 0.1], 95))
    assert [w["id"] for w in s["worst"]] == ["b", "c"]


def test_all_positive_axis_has_zero_max_neg():
    s = deviation_statistics(["a", "b"], [[0.1, 0.1, 0.1], [0.2, 0.2, 0.2]])
    assert s["axes"]["z"]["max_neg"] == 0.0 and set(s["axes"]) == {"x", "y", "z"}


def test_verdict_simple_acceptance_is_radial_per_point():
    ref = np.zeros((3, 2))
    measured = np.array([[0.06, 0.06], [0.0, 0.05], [0.0, 0.0]])  # first: radial 0.0849
    assert verify_points("abc", measured, ref, tolerance_mm=0.09).verdict == "pass"
    v = verify_points("abc", measured, ref, tolerance_mm=0.08)
    assert v.verdict == "fail" and v.failing_ids == ("a",)
    assert verify_points("abc", measured, ref).verdict == "not judged"


def test_verification_dict_lists_every_point():
    v = verify_points(["p<1>"], [[1.0, 2.0, 3.5]], [[1.0, 2.0, 3.0]], 1.0)
    d = v.to_dict()
    assert d["schema"] == "metro.verification" and d["points"][0]["deviation_mm"]["z"] == 0.5
    assert d["points"][0]["within_tolerance"] is True


@pytest.mark.parametrize("tol", [0.0, -1.0])
def test_bad_tolerance(tol):
    with pytest.raises(InputError, match="tolerance must be > 0"):
        verify_points(["a"], [[0.0, 0.0]], [[0.0, 0.0]], tol)
