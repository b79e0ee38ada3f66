"""Decision rules for conformity: simple acceptance and guard-banded acceptance.

Following ILAC-G8:09/2019 and JCGM 106:2012, the rule is stated with every verdict.

simple
    pass when every check point's radial deviation |d| <= tolerance (the uncertainty is
    reported but does not move the limit: "shared risk").
guard-banded
    the acceptance limit is the tolerance reduced by the expanded uncertainty U (95 %) of each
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
        "fail when |deviation| - U > tolerance, conditional in between (U: expanded "
        "uncertainty of the deviation at 95 % coverage)"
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


CAPABILITY_LIMIT = 1 / 3  # U/T above this: the measurement capability is marginal


def capability(section: str, measured_abs_mm, tolerance_mm, expanded_uncertainty_mm,
               rule: str = "simple", limit: float = CAPABILITY_LIMIT,
               items: str = "point(s)") -> dict:
    """How well a measurement with uncertainty U can decide conformity to a tolerance T.

    ``U/T`` is taken at the worst point (largest U relative to its own T). Above ``limit``
    (1/3 by default, a common rule of thumb for a test uncertainty ratio) the capability is
    *marginal*; with U >= T it is *inadequate*: T - U < 0, so under the guard-banded rule no
    point can ever be accepted. Under simple acceptance the risk taken is stated: the accepted
    points with ``T - U < |d| <= T`` could be out of tolerance.

    Parameters
    ----------
    section : str
        What is judged, in words ("2-D points", "lengths").
    measured_abs_mm, tolerance_mm, expanded_uncertainty_mm : array_like, shape (n,)
        |deviation| (or |dL|), the tolerance (a scalar, or per point such as an MPE) and U.

    Returns
    -------
    dict
        ``U_over_T``, ``limit``, ``status`` (adequate | marginal | inadequate), ``at_risk``
        (accepted points within U of T), ``risk`` (simple rule: that risk in words, else
        None), ``findings`` [{kind, message}] (marginal or inadequate capability).

    Examples
    --------
    >>> c = capability("2-D points", [0.05, 0.09], 0.1, [0.06, 0.06])
    >>> round(c["U_over_T"], 2), c["status"], c["at_risk"]
    (0.6, 'marginal', 2)
    """
    d = np.asarray(measured_abs_mm, dtype=float)
    T = np.broadcast_to(np.asarray(tolerance_mm, dtype=float), d.shape)
    U = np.broadcast_to(np.asarray(expanded_uncertainty_mm, dtype=float), d.shape)
    ratio = float(np.max(U / T))
    status = "adequate" if ratio <= limit else "marginal" if ratio < 1 else "inadequate"
    accepted = d <= T
    at_risk = int(np.sum(accepted & (d > T - U)))
    findings = []
    if status == "inadequate":
        findings.append({"kind": "no acceptance possible", "message": (
            f"{section}: U/T = {ratio:.2f} (U >= T): T - U < 0, so no point can be accepted "
            "under the guard-banded rule; more control points (a smaller calibration term), "
            "less image noise or a more accurate CMM reference would help")})
    elif status == "marginal":
        findings.append({"kind": "capability marginal", "message": (
            f"{section}: U/T = {ratio:.2f}, above {limit:.2g}: the measurement capability is "
            f"marginal (U takes {ratio:.0%} of the tolerance)")})
    risk = None
    if rule == "simple":
        n = int(accepted.sum())
        risk = (f"simple acceptance takes the risk: {at_risk} of {n} accepted {items} lie "
                "within U of the tolerance (T - U < |d| <= T) and could be out of tolerance"
                if at_risk else
                f"simple acceptance: none of the {n} accepted {items} lies within U of the "
                "tolerance")
    return {"U_over_T": ratio, "limit": limit, "status": status, "at_risk": at_risk,
            "risk": risk, "findings": findings}
