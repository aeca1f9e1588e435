"""Online estimation of the soil from the rover's own sensors (issue 14).

* :class:`SoilEstimator`: a moving-horizon fit of the contact the controller uses
  (F_m, l/K, R_r at the static load) from the commanded torques, the encoders, the
  Doppler ground velocity and the gyro; ``.update``, ``.soil``, ``.uncertainty``,
  ``.reset``.
* :func:`fit_log`: the offline batch fit of a whole log (the oracle).
* :mod:`~qprover.estimation.identifiability`: what the measurements can identify.
* :mod:`~qprover.estimation.mapping`: the contact and the full soil it stands for.

The method and its justification are in ``docs/estimation.md``.
"""

from __future__ import annotations

from .estimator import SoilEstimator, SoilUncertainty
from .identifiability import rank_report, sensitivity
from .mapping import Contact, contact_of, patch_from_contact, soil_from_contact
from .offline import FitResult, fit_log
from .report import contact_errors, estimate_metrics

__all__ = [
    "Contact",
    "FitResult",
    "SoilEstimator",
    "SoilUncertainty",
    "contact_errors",
    "contact_of",
    "estimate_metrics",
    "fit_log",
    "patch_from_contact",
    "rank_report",
    "sensitivity",
    "soil_from_contact",
]
