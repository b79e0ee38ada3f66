"""How a result and its uncertainty are written: U to two significant digits (GUM 7.2.6).

GUM 7.2.6: the numerical values of an estimate and its uncertainty should not be given with an
excessive number of digits; two significant digits for U are enough, and the estimate is
rounded to the same last digit as U. One place does it, so the terminal and the report agree.
"""

from __future__ import annotations

import math


def decimals_for(uncertainty: float, digits: int = 2) -> int:
    """Decimal places that show ``uncertainty`` with ``digits`` significant digits (>= 0).

    Examples
    --------
    >>> decimals_for(0.0478), decimals_for(0.5), decimals_for(1.23), decimals_for(0.1)
    (3, 2, 1, 2)
    """
    if not math.isfinite(uncertainty) or uncertainty <= 0:
        return 4
    # Round first: 0.0996 to two digits is 0.10, which needs 2 decimals, not 3.
    exponent = math.floor(math.log10(abs(uncertainty)))
    rounded = round(uncertainty, digits - 1 - exponent)
    exponent = math.floor(math.log10(abs(rounded)))
    return max(0, digits - 1 - exponent)


def format_uncertainty(uncertainty: float, digits: int = 2) -> str:
    """``uncertainty`` with ``digits`` significant digits, trailing zeros kept.

    Examples
    --------
    >>> format_uncertainty(0.04776), format_uncertainty(1.0003), format_uncertainty(0.0996)
    ('0.048', '1.0', '0.10')
    """
    return f"{uncertainty:.{decimals_for(uncertainty, digits)}f}"


def format_like(value: float, uncertainty: float, signed: bool = False) -> str:
    """``value`` rounded to the last digit of ``uncertainty`` written to two digits.

    Examples
    --------
    >>> format_like(0.45000460, 0.0478), format_like(-0.0345, 0.5, signed=True)
    ('0.450', '-0.03')
    """
    return f"{value:{'+' if signed else ''}.{decimals_for(uncertainty)}f}"
