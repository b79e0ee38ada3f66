"""metro: calibration and metrology for vision-guided robot cells.

Fits image->world transforms (plane models, camera models, DLT), proves their accuracy in
millimetres on CMM points the fit never saw, and exports the verified transform.
Conventions (units, frames, pixel origin, ``T_a_b``): ``docs/conventions.md``.
"""

__version__ = "0.1.0"
