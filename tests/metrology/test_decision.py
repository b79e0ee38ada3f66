import pytest

from metro.errors import InputError
from metro.metrology.decision import overall_verdict, point_decisions
from metro.metrology.deviation import verify_points


def test_simple_ignores_uncertainty():
    assert point_decisions([0.09, 0.11], 0.1, "simple", [0.05, 0.05]) == ["pass", "fail"]


def test_guard_band_zones():
    r = [0.02, 0.08, 0.12, 0.2]
    assert point_decisions(r, 0.1, "guard-banded", 0.03) == [
        "pass",
        "conditional pass",
        "conditional fail",
        "fail",
    ]


def test_guard_band_needs_uncertainty():
    with pytest.raises(InputError, match="needs the expanded uncertainty"):
        point_decisions([0.1], 0.2, "guard-banded")


def test_unknown_rule():
    with pytest.raises(InputError, match="unknown decision rule 'lenient'"):
        point_decisions([0.1], 0.2, "lenient")


def test_worst_decides():
    assert overall_verdict(["pass", "conditional fail", "conditional pass"]) == "conditional fail"
    assert overall_verdict(["pass", "fail", "conditional fail"]) == "fail"


def test_verification_records_rule_and_u():
    v = verify_points(
        ["a", "b"],
        [[0.0, 0.05], [0.0, 0.0]],
        [[0.0, 0.0], [0.0, 0.0]],
        0.06,
        rule="guard-banded",
        expanded_uncertainty_mm=[0.02, 0.02],
    )
    assert v.verdict == "conditional pass" and v.failing_ids == ("a",)
    d = v.to_dict()
    assert d["rule"] == "guard-banded" and "JCGM 106" in d["decision_rule"]
    assert d["points"][0]["U_mm"] == 0.02 and d["points"][0]["decision"] == "conditional pass"
    # Same deviations under simple acceptance: a plain pass.
    assert (
        verify_points(["a", "b"], [[0.0, 0.05], [0.0, 0.0]], [[0.0, 0.0], [0.0, 0.0]], 0.06).verdict
        == "pass"
    )
