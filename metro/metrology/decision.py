"""Decision rules for conformity: simple acceptance and guard-banded acceptance.

Following ILAC-G8:09/2019 and JCGM 106:2012, the rule is stated with every verdict.

simple
    pass when every check point's radial deviation |d| <= tolerance (the uncertainty is
    reported but does not move the limit: "shared risk").
guard-banded
    the acceptance limit is the tolerance reduced by the expanded uncertainty U (k = 2) of each
    point's deviation: ``|d| + U <= tol`` passes; ``|d| - U > tol`` fails; in between the result
    is *conditional* (conditional pass when |d| <= tol, conditional fail when |d| > tol). The
    cell's verdict is the worst of its points: fail > conditional fail > conditional pass > pass.
"""

from __future__ import annotations

import numpy as np

from metro.errors import InputError

RULES = {
    "simple": "simple acceptance (ILAC-G8): pass when every check point's |deviation| <= tolerance",
    "guard-banded": (
        "guard-banded acceptance (ILAC-G8, JCGM 106): pass when |deviation| + U <= tolerance, "
        "fail when |deviation| - U > tolerance, conditional in between (U expanded, k = 2)"
    ),
}
_ORDER = ("pass", "conditional pass", "conditional fail", "fail")


def point_decisions(radial_mm, tolerance_mm: float, rule: str = "simple",
                    expanded_uncertainty_mm=None) -> list[str]:
    """The decision at each point: ``pass``, ``fail`` or (guard-banded) a conditional one."""
    if rule not in RULES:
        raise InputError(f"unknown decision rule {rule!r}; expected one of: {', '.join(RULES)}")
    r = np.asarray(radial_mm, dtype=float)
    if rule == "simple":
        return ["pass" if x <= tolerance_mm else "fail" for x in r]
    if expanded_uncertainty_mm is None:
        raise InputError("the guard-banded rule needs the expanded uncertainty U of each point")
    U = np.broadcast_to(np.asarray(expanded_uncertainty_mm, dtype=float), r.shape)
    out = []
    for x, u in zip(r, U, strict=True):
        if x + u <= tolerance_mm:
            out.append("pass")
        elif x - u > tolerance_mm:
            out.append("fail")
        else:
            out.append("conditional pass" if x <= tolerance_mm else "conditional fail")
    return out


def overall_verdict(decisions: list[str]) -> str:
    """The worst decision of all points (fail > conditional fail > conditional pass > pass).

    >>> overall_verdict(["pass", "conditional pass", "pass"])
    'conditional pass'
    """
    if not decisions:
        raise InputError("no decisions to combine")
    return max(decisions, key=_ORDER.index)
