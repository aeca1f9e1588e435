"""Linear analysis of the wheel-slip loop (the PI of Fig. 9), with python-control.

* :func:`plant` / :func:`minimal_plant`: the slip plant linearised about (v0, s0), from
  motor torque [N m] to slip [-], with the wheel inertia, the local slope dF_t/ds and the
  body's translational dynamics (quarter mass, F_n of Eq. 21). Derivation in
  ``docs/stability.md``.
* :class:`PIGains`, :class:`SampleHold`, :func:`loop_transfer`: the PI and the open loop,
  continuous or with the sample-and-hold of the control rate (``c2d`` or Padé).
* :func:`loop_margins`, :func:`analyze`, :func:`margin_map`: gain and phase margins,
  crossover, Ms from S itself, closed-loop bandwidth, stability.
* :func:`loop_response` and :mod:`~qprover.slip_loop.plots`: data, then figures.
* :func:`loopshape`: PI gains (a pair or scheduled on speed) for a target crossover,
  phase margin and Ms over an envelope, with every point where the targets are missed.
* :func:`slip_loop_study`: the study behind ``qprover analyze slip-loop``, as data (it
  writes no file; :mod:`analysis.slip_loop_study` writes it).

Plotting functions live in :mod:`qprover.slip_loop.plots` (imported on demand, so that
importing this package does not import matplotlib).
"""

from __future__ import annotations

from ..extras import require_all as _require_all

_require_all("slip-loop", "qprover.slip_loop (the linear analysis)", ("control",))

from .design import GainSchedule, LoopShapingResult, LoopTargets, TargetMiss, loopshape
from .loop import PIGains, SampleHold, loop_transfer, pi_controller, sampled_plant
from .margins import (
    LoopMargins,
    MarginMap,
    MarginRow,
    analyze,
    critical_speed,
    loop_margins,
    margin_map,
)
from .plant import V0_RANGE, OperatingPoint, minimal_plant, operating_point, plant
from .response import LoopResponse, loop_response, lti_response
from .study import SlipLoopStudy, paper_gain_sets, slip_loop_study

__all__ = [
    "V0_RANGE",
    "GainSchedule",
    "LoopMargins",
    "LoopResponse",
    "LoopShapingResult",
    "LoopTargets",
    "MarginMap",
    "MarginRow",
    "OperatingPoint",
    "PIGains",
    "SampleHold",
    "SlipLoopStudy",
    "TargetMiss",
    "analyze",
    "critical_speed",
    "loop_margins",
    "loop_response",
    "loop_transfer",
    "loopshape",
    "lti_response",
    "margin_map",
    "minimal_plant",
    "operating_point",
    "paper_gain_sets",
    "pi_controller",
    "plant",
    "sampled_plant",
    "slip_loop_study",
]
