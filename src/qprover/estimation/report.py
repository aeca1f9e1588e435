"""What a run reports of its soil estimate (``metrics.json``, ``docs/estimation.md``)."""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any

from ..terramechanics import Soil
from ..vehicle import VehicleParams
from .estimator import SoilEstimator
from .mapping import Contact, contact_of

__all__ = ["ERROR_SLIPS", "contact_errors", "estimate_metrics"]

#: Slips at which metrics.json reports the relative error of F_t.
ERROR_SLIPS = (0.2, 0.6)


def contact_errors(estimate: Contact, truth: Contact) -> dict[str, float]:
    """Relative errors (estimate / truth - 1) of F_tmax, R_r and F_t at
    :data:`ERROR_SLIPS`, all at the static load."""
    out = {"F_tmax": estimate.F_tmax / truth.F_tmax - 1.0,
           "R_r": estimate.R_r / truth.R_r - 1.0 if truth.R_r > 0.0 else math.nan}
    for s in ERROR_SLIPS:
        out[f"F_t_s{s:g}"] = estimate.traction(s) / truth.traction(s) - 1.0
    return out


def estimate_metrics(estimator: SoilEstimator, truth: Soil,
                     vehicle: VehicleParams) -> dict[str, Any]:
    """``soil_estimate`` (every :class:`Soil` field of the final estimate),
    ``soil_estimate_error`` (its :func:`contact_errors` against ``truth``, the terrain
    under the rover at the end) and ``soil_estimate_uncertainty``."""
    soil = estimator.soil
    return {
        "soil_estimate": {f.name: float(getattr(soil, f.name)) for f in fields(Soil)},
        "soil_estimate_error": contact_errors(estimator.contact, contact_of(truth, vehicle)),
        "soil_estimate_uncertainty": estimator.uncertainty.to_dict(),
    }
