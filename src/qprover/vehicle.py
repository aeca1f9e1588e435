"""Vehicle parameters of the four-wheel skid-steering rover and its force geometry.

Frames and wheel numbering (``docs/theory.md``, *Conventions*): body frame x forward, y left;
wheel 1 rear right (-a, -b), 2 front right (+a, -b), 3 front left (+a, +b), 4 rear
left (-a, +b). The yaw moment about G is ``M = sum(x_i F_y,i - y_i F_x,i)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ParameterError
from .physics.wrench import lateral_map, traction_map
from .terramechanics import Wheel
from .validation import check_fields, replace_fields

__all__ = ["GRAVITY", "VehicleParams"]

#: Gravitational acceleration [m/s^2] (Eq. 21).
GRAVITY = 9.81


def _readonly(a: NDArray[np.float64]) -> NDArray[np.float64]:
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class VehicleParams:
    """Mass, inertia and geometry of the rover (SI units).

    Parameters
    ----------
    m_c : float
        Chassis mass [kg].
    m_r : float
        Mass of one wheel [kg].
    J : float
        Spin inertia of one wheel about its axle [kg m^2].
    radius : float
        Wheel radius R [m].
    width : float
        Wheel width w_w [m].
    a : float
        Half wheelbase [m] (longitudinal distance from G to an axle).
    b : float
        Half track width [m] (lateral distance from G to a wheel).
    yaw_inertia : float
        Yaw inertia of the whole vehicle about G [kg m^2].
    torque_limit : float
        Motor torque limit, the same for the four motors [N m].
    """

    m_c: float
    m_r: float
    J: float
    radius: float
    width: float
    a: float
    b: float
    yaw_inertia: float
    torque_limit: float

    def __post_init__(self) -> None:
        positive = {"m_c": "kg", "J": "kg m^2", "radius": "m", "width": "m", "a": "m",
                    "b": "m", "yaw_inertia": "kg m^2", "torque_limit": "N m"}
        check_fields(self, {"m_r": dict(ge=0.0, unit="kg"),
                            **{k: dict(gt=0.0, unit=u) for k, u in positive.items()}})

    # -- constructors -------------------------------------------------------------------

    @staticmethod
    def plate_yaw_inertia(m_c: float, m_r: float, a: float, b: float) -> float:
        """Yaw inertia [kg m^2] of a uniform 2a x 2b chassis plate plus four wheel point
        masses at (+-a, +-b): ``m_c (a^2 + b^2) / 3 + 4 m_r (a^2 + b^2)``."""
        return m_c * (a * a + b * b) / 3.0 + 4.0 * m_r * (a * a + b * b)

    @classmethod
    def paper(cls, **overrides: Any) -> VehicleParams:
        """Table I of the paper plus the project's documented assumptions.

        The yaw inertia (plate plus point masses, 1.52 kg m^2) and the 5 N m motor
        torque limit are not in Table I; ``docs/theory.md``, *Conventions*, fixes them. Keyword
        arguments override single fields.
        """
        m_c, m_r, a, b = 14.0, 1.0, 0.35, 0.23
        values: dict[str, Any] = dict(
            m_c=m_c,
            m_r=m_r,
            J=1.03e-2,
            radius=0.10,
            width=0.06,
            a=a,
            b=b,
            yaw_inertia=cls.plate_yaw_inertia(m_c, m_r, a, b),
            torque_limit=5.0,
        )
        unknown = set(overrides) - set(values)
        if unknown:
            raise ParameterError(
                f"VehicleParams has no field(s) {sorted(unknown)}: expected one of {list(values)}"
            )
        values.update(overrides)
        return cls(**values)

    def replace(self, **changes: Any) -> VehicleParams:
        """Return a copy with some fields changed (validated again)."""
        return replace_fields(self, changes)  # type: ignore[no-any-return]

    # -- derived quantities -------------------------------------------------------------

    @property
    def total_mass(self) -> float:
        """Chassis plus four wheels [kg]."""
        return self.m_c + 4.0 * self.m_r

    @property
    def normal_load(self) -> float:
        """Static normal load per wheel F_n = (m_c + 4 m_r) g / 4 [N] (Eq. 21)."""
        return self.total_mass * GRAVITY / 4.0

    @property
    def wheel(self) -> Wheel:
        """The wheel geometry as a :class:`~qprover.terramechanics.Wheel`."""
        return Wheel(radius=self.radius, width=self.width)

    @cached_property
    def wheel_positions(self) -> NDArray[np.float64]:
        """(4, 2) wheel positions (x, y) in the body frame [m], wheels 1-4 in order."""
        a, b = self.a, self.b
        return _readonly(np.array([[-a, -b], [a, -b], [a, b], [-a, b]], dtype=float))

    @cached_property
    def A_t(self) -> NDArray[np.float64]:
        """(2, 4) map from the wheels' longitudinal forces to (F_X, M_psi) (Eq. 17,
        :func:`~qprover.physics.wrench.traction_map`)."""
        return _readonly(traction_map(self.b))

    @cached_property
    def A_l(self) -> NDArray[np.float64]:
        """(2, 4) map from the wheels' lateral forces to (F_X, M_psi) (Eq. 18 corrected,
        :func:`~qprover.physics.wrench.lateral_map`)."""
        return _readonly(lateral_map(self.a))
