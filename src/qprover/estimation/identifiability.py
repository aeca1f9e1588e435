"""Identifiability of the soil from what the rover measures (``docs/estimation.md``).

The measurement model of the estimator sees the soil only through each wheel's traction
``F_t(s; F_n)`` (the spin equation) and the sum of drawbar pulls (the body equation,
i.e. R_r). :func:`sensitivity` builds the sensitivity matrix of those outputs, at the
slips and loads a manoeuvre visits, to the logarithms of the Bekker-Janosi parameters;
:func:`rank_report` gives its singular values and numerical rank. The Fisher information
of the fit is ``S^T W S`` with ``W`` the inverse noise variances, so its rank is the
rank of S.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from ..terramechanics import ContactModel, Soil, Wheel

__all__ = ["PARAMETERS", "rank_report", "sensitivity"]

#: The parameters of the sensitivity matrix (columns), in their logarithms.
PARAMETERS = ("n", "k_c", "k_phi", "c", "tan_phi", "K")


def _outputs(soil: Soil, wheel: Wheel, slips: Sequence[float],
             loads: Sequence[float]) -> NDArray[np.float64]:
    cm = ContactModel(soil, wheel)
    out = []
    for Fn in loads:
        p = cm.patch(Fn)
        out += [p.traction(s) for s in slips]
        out.append(p.R_r)
    return np.array(out)


def _with(soil: Soil, name: str, value: float) -> Soil:
    if name == "tan_phi":
        return soil.replace(phi=math.atan(value))
    return soil.replace(**{name: value})


def _value(soil: Soil, name: str) -> float:
    return math.tan(soil.phi) if name == "tan_phi" else float(getattr(soil, name))


def sensitivity(
    soil: Soil,
    wheel: Wheel,
    slips: Sequence[float],
    loads: Sequence[float],
    *,
    rel_step: float = 1e-5,
) -> NDArray[np.float64]:
    """Sensitivity matrix ``d y / d ln(theta)`` by central differences.

    Rows: for each load, ``F_t(s)`` at each slip then ``R_r``, each divided by the
    output's scale (the load's F_tmax) so that rows are comparable. Columns:
    :data:`PARAMETERS` (k_c is perturbed additively when it is 0).
    """
    scale = np.concatenate([np.full(len(slips) + 1, ContactModel(soil, wheel).max_traction(F))
                            for F in loads])
    cols = []
    for name in PARAMETERS:
        v = _value(soil, name)
        h = rel_step * v if v > 0.0 else rel_step
        up = _outputs(_with(soil, name, v + h), wheel, slips, loads)
        dn = _outputs(_with(soil, name, max(v - h, 0.0)), wheel, slips, loads)
        step = h + min(h, v)
        cols.append((up - dn) / step * (v if v > 0.0 else 1.0))
    return np.column_stack(cols) / scale[:, None]


def rank_report(S: NDArray[np.float64], rtol: float = 1e-6) -> tuple[NDArray[np.float64], int]:
    """Singular values of ``S`` (largest first) and its numerical rank (those above
    ``rtol`` times the largest)."""
    sv = np.asarray(np.linalg.svd(S, compute_uv=False), dtype=np.float64)
    return sv, int(np.sum(sv > rtol * sv[0]))
