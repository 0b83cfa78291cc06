"""Validation cases against analytic references (../shared/REFERENCE.md §5), as code and as `warpgut validate`.

Each case declares its parameters (every physical one is a flag named after the quantity) and returns a
result with the JSON contract: case, params (every value used, SI), measured, reference, error (relative,
defined in docs/validation.md), tolerance, passed.
"""

from warpgut.validate.base import CASES, Case, Param, run_case
from warpgut.validate import (  # noqa: F401  (register the cases)
    brittle_bar, contact_cases, drift, hydrostatic, peristalsis, piston, plate, poiseuille, rest, rings, yield_block)

__all__ = ["CASES", "Case", "Param", "run_case"]
