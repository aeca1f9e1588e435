"""The options both simulators share and the checks of the plant's own arguments.

Generic checks are qprover's (:mod:`qprover.validation`: ``check_range``,
``check_finite``, ``four``); this module holds only what is the plant's: the divergence
bounds :class:`SanityLimits`, unknown keywords, integer counts, the lateral-law options,
the ``body_access`` option, the sensor-noise seed and the motor torques. Each check
raises :class:`qprover.errors.ParameterError` naming the field, the value and what was
expected.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from qprover.errors import ParameterError
from qprover.validation import check_choice, check_fields, check_range, four

from .body import BODY_ACCESS, BodyAccess
from .wheel_set import RELAXATION_CODES, RelaxationLaw

__all__ = [
    "SanityLimits",
    "check_body_access",
    "check_cap",

    "check_int",
    "check_relaxation",
    "check_torque",
    "check_torques",
    "four_floats",
    "make_rng",
    "reject_unknown",
]


@dataclass(frozen=True, slots=True)
class SanityLimits:
    """Bounds beyond which the state counts as diverged.

    Parameters
    ----------
    body_speed : float
        Largest ground speed of G [m/s] (default 50).
    rim_speed : float
        Largest rim speed ``|R omega|`` of any wheel [m/s] (default 100).
    yaw_rate : float
        Largest ``|yaw rate|`` [rad/s] (default 100).
    """

    body_speed: float = 50.0
    rim_speed: float = 100.0
    yaw_rate: float = 100.0

    def __post_init__(self) -> None:
        units = {"body_speed": "m/s", "rim_speed": "m/s", "yaw_rate": "rad/s"}
        check_fields(self, {k: dict(gt=0.0, unit=u) for k, u in units.items()})


def reject_unknown(owner: str, unknown: dict[str, Any], known: Sequence[str]) -> None:
    """Raise if ``unknown`` (a ``**kwargs`` catch-all) holds any keyword."""
    if unknown:
        raise ParameterError(
            f"{owner} got unknown keyword(s) {sorted(unknown)}: expected one of {list(known)}"
        )


def check_int(owner: str, name: str, value: Any, lo: int) -> int:
    """``value`` as an int ``>= lo`` (bools refused)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < lo:
        raise ParameterError(f"{owner}.{name} = {value!r}: expected an integer >= {lo}")
    return int(value)


def check_relaxation(owner: str, value: Any) -> RelaxationLaw:
    """The ``lateral_relaxation`` option: one of ``RELAXATION_CODES``."""
    return check_choice(  # type: ignore[return-value]
        owner, "lateral_relaxation", value, tuple(RELAXATION_CODES),
        "'max' (V_roll = max(|R omega|, |v_x|)), 'rim' (V_roll = |R omega|) or 'ground' "
        "(V_roll = max(|R omega|, hypot(v_x, v_y)))")


def check_cap(owner: str, value: Any) -> float:
    """The ``lateral_cap`` option: a positive multiple of d_ls, or ``math.inf``."""
    if isinstance(value, float | int) and value == math.inf:
        return math.inf
    return check_range(owner, "lateral_cap", value, gt=0.0, unit="multiples of d_ls")


def check_body_access(owner: str, value: Any) -> BodyAccess:
    """The ``body_access`` option: one of :data:`planar_sim.body.BODY_ACCESS`."""
    return check_choice(  # type: ignore[return-value]
        owner, "body_access", value, tuple(BODY_ACCESS),
        "'memory' (the cpBody struct's memory, once its layout is verified), 'functions' "
        "(Chipmunk's C functions) or 'api' (pymunk's public API)")


def make_rng(seed: Any) -> tuple[np.random.Generator, Any]:
    """The sensor-noise generator for ``seed``, and the SeedSequence that restarts it
    at each reset (None for a Generator given as it is)."""
    if isinstance(seed, np.random.Generator):
        return seed, None
    if seed is None or (isinstance(seed, int | np.integer) and not isinstance(seed, bool)):
        ss = np.random.SeedSequence(None if seed is None else int(seed))
        return np.random.default_rng(ss), ss
    raise ParameterError(
        f"seed = {seed!r}: expected None, an integer or a numpy.random.Generator"
    )


def four_floats(owner: str, name: str, value: Any) -> list[float]:
    """``value`` as four finite Python floats (:func:`qprover.validation.four`)."""
    return four(value, f"{owner}.{name}").tolist()  # type: ignore[no-any-return]


def check_torque(torque: Any) -> float:
    """One motor torque [N m] as a finite float (bools and non-numbers refused)."""
    if isinstance(torque, bool) or not isinstance(torque, float | int | np.floating):
        raise ParameterError(f"torque = {torque!r}: expected a finite number [N m]")
    g = float(torque)
    if not math.isfinite(g):
        raise ParameterError(f"torque = {torque!r} is not finite: expected [N m]")
    return g


def check_torques(torques: Any) -> tuple[float, float, float, float]:
    """Return four finite floats or raise ParameterError (shape, NaN, inf, type)."""
    if type(torques) is tuple and len(torques) == 4:
        g1, g2, g3, g4 = torques
        # Fast path: four plain floats (x - x == 0 is False for NaN and inf).
        if (
            type(g1) is float
            and type(g2) is float
            and type(g3) is float
            and type(g4) is float
            and g1 - g1 == 0.0
            and g2 - g2 == 0.0
            and g3 - g3 == 0.0
            and g4 - g4 == 0.0
        ):
            return g1, g2, g3, g4
    if isinstance(torques, np.ndarray):
        if torques.shape != (4,):
            raise ParameterError(
                f"torques has shape {torques.shape}: expected four motor torques, shape (4,) "
                "[N m]"
            )
        items = torques.tolist()
    elif isinstance(torques, list | tuple):
        if len(torques) != 4:
            raise ParameterError(
                f"torques = {torques!r} has {len(torques)} values: expected four motor "
                "torques [N m]"
            )
        items = list(torques)
    else:
        raise ParameterError(
            f"torques = {torques!r}: expected a sequence or array of four motor torques [N m]"
        )
    for g in items:
        if isinstance(g, bool) or not (
            isinstance(g, int | float | np.integer | np.floating)
            or (isinstance(g, np.ndarray) and g.ndim == 0 and g.dtype.kind in "iuf")
        ):
            raise ParameterError(f"torques = {torques!r}: expected four real numbers [N m]")
    g1, g2, g3, g4 = (float(g) for g in items)
    if not (math.isfinite(g1) and math.isfinite(g2) and math.isfinite(g3) and math.isfinite(g4)):
        raise ParameterError(f"torques = {torques!r} contains NaN or inf: expected finite [N m]")
    return g1, g2, g3, g4
