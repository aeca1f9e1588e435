"""The saturated allocation QP: its data, in one place, for every solver.

For one vehicle geometry (a, b) and a request, the QP is

    min_x  ||W (A_t x - t)||^2 + eps ||x||^2    s.t.  lower <= x <= upper

with ``x`` the four drawbar pulls DP_i [N], ``t = F* - A_l F_l`` the part of the
desired wrench F* = (F_X [N], M_psi [N m]) left to the drawbar pulls once the
estimated lateral forces F_l [N] are accounted for (Eq. 19, corrected as in
``docs/theory.md``, *Conventions*), ``W = diag(w_X, w_psi)`` and ``eps`` the regularization.

In the standard form ``1/2 x' P x + q' x`` used by the QP back ends,

    P = 2 (A_t' W^2 A_t + eps I),    q = -2 A_t' W^2 t.

``A_t`` has two distinct columns: wheels 1, 2 (right side, y = -b) share (1, b) and
wheels 3, 4 (left side, y = +b) share (1, -b) (Eq. 17). So with the side constants

    alpha = w_X^2 + w_psi^2 b^2,   beta = w_X^2 - w_psi^2 b^2,
    c_R = w_X^2 t_X + w_psi^2 b t_psi,   c_L = w_X^2 t_X - w_psi^2 b t_psi,

``A_t' W^2 A_t`` is ``alpha`` between two wheels of one side and ``beta`` across
sides, and ``q = -2 (c_R, c_R, c_L, c_L)``. :class:`AllocationQP` holds these
constants; the solvers (``exact.py`` and ``backends/``) only read them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ParameterError
from ..physics import lateral_map, lateral_moment, traction_map
from ..validation import check_range
from ..vehicle import VehicleParams

__all__ = [
    "DEFAULT_REGULARIZATION",
    "AllocationQP",
    "default_weights",
    "unpack_request",
]

#: Default eps of the QP [1/N^2] (the weights are in 1/N and 1/(N m), so the objective
#: is dimensionless). Small enough that it shrinks the unsaturated answer by only
#: ``eps / (4 w_X^2)`` and ``eps / (4 w_psi^2 b^2)`` relative (0.025 % at the neutral
#: weights), large enough that OSQP resolves the split between the two wheels of a
#: side, whose curvature it alone sets (measured in docs/allocation.md).
DEFAULT_REGULARIZATION = 1e-3


def default_weights(vehicle: VehicleParams) -> tuple[float, float]:
    """The neutral force / moment weights ``(1, 1/b)`` [1/N, 1/(N m)].

    ``M_psi / b`` is the differential side force [N] that makes the moment, so with
    ``w_psi = w_X / b`` a newton of missing forward force and a newton of missing
    differential side force cost the same. In the side totals the objective then
    splits into ``2 (S_R - t_R)^2 + 2 (S_L - t_L)^2`` with ``t_R, t_L`` the
    pseudo-inverse's side totals: neither force nor moment is favoured.
    """
    return (1.0, 1.0 / vehicle.b)


_NDARRAY = np.ndarray
_isfinite = math.isfinite


def _bad_request(wrench: Any, lateral: Any, lower: Any, upper: Any) -> ParameterError:
    return ParameterError(
        f"allocation request wrench = {wrench!r}, lateral = {lateral!r}, lower = {lower!r}, "
        f"upper = {upper!r}: expected 2, 4, 4 and 4 real numbers [N, N m]"
    )


def unpack_request(
    wrench: ArrayLike, lateral: ArrayLike, lower: ArrayLike, upper: ArrayLike, a: float
) -> tuple[float, float, Sequence[float], Sequence[float]]:
    """Check one allocation request and return ``(t_X, t_psi, lower, upper)``.

    ``t = F* - A_l F_l`` (Eq. 19 with ``A_l`` of Eq. 18 as corrected in
    ``docs/theory.md``: ``A_l = [[0,0,0,0],[-a,a,a,-a]]``) as numbers (the caller's
    floats, or ints); the bounds come back as lists of 4 numbers.

    This is the check every allocator runs on its hot path (``docs/allocation.md``): lengths,
    finiteness of the target (a NaN or inf anywhere in ``wrench`` or ``lateral``
    reaches it), finiteness of the bounds and ``lower_i <= upper_i``. Arrays are
    converted with ``tolist``; the bounds to lists (lists are used as they are).

    Raises
    ------
    ParameterError
        Naming the arguments, their values and what was expected.
    """
    w: Any = wrench
    lat: Any = lateral
    lo: Any = lower
    hi: Any = upper
    try:
        if type(w) is _NDARRAY:
            w = w.tolist()
        if type(lat) is _NDARRAY:
            lat = lat.tolist()
        if type(lo) is not list:
            lo = lo.tolist() if type(lo) is _NDARRAY else list(lo)
        if type(hi) is not list:
            hi = hi.tolist() if type(hi) is _NDARRAY else list(hi)
        fx, mz = w
        f1, f2, f3, f4 = lat
        l1, l2, l3, l4 = lo
        h1, h2, h3, h4 = hi
        # x + 0.0 rejects strings (and float() complex numbers) before the kernel sees them
        t_psi = mz - lateral_moment(a, float(f1 + 0.0), float(f2 + 0.0), float(f3 + 0.0),
                                    float(f4 + 0.0))  # Eq. 19: t = F* - A_l F_l
        # NaN and inf propagate through a sum, so one isfinite checks them all
        # (magnitudes beyond ~1e307 N are rejected too, as overflowing).
        finite = _isfinite(fx + t_psi)
        ordered = _isfinite(l1 + l2 + l3 + l4 + h1 + h2 + h3 + h4) and (
            l1 <= h1 and l2 <= h2 and l3 <= h3 and l4 <= h4
        )
    except (TypeError, ValueError):
        raise _bad_request(wrench, lateral, lower, upper) from None
    if not finite:
        raise ParameterError(
            f"wrench = {wrench!r}, lateral = {lateral!r}: expected finite values [N, N m]"
        )
    if not ordered:
        raise ParameterError(
            f"lower = {lower!r}, upper = {upper!r}: expected finite bounds with "
            f"lower <= upper, wheel by wheel [N]"
        )
    return fx, t_psi, lo, hi


@dataclass(frozen=True)
class AllocationQP:
    """The saturated allocation QP for one vehicle geometry.

    Parameters
    ----------
    a : float
        Half wheelbase [m] (enters through ``A_l``).
    b : float
        Half track width [m] (enters through ``A_t``).
    weights : tuple of float
        ``(w_X, w_psi)`` [1/N, 1/(N m)]: the priority of the force and of the moment
        residual; both > 0.
    regularization : float
        ``eps`` > 0 [1/N^2]: the weight of ``||x||^2``, which makes the optimum unique
        and splits each side's total between its wheels.
    """

    a: float
    b: float
    weights: tuple[float, float]
    regularization: float
    alpha: float = field(init=False, repr=False)
    beta: float = field(init=False, repr=False)
    wx2: float = field(init=False, repr=False)
    wpsi2_b: float = field(init=False, repr=False)
    free_a: float = field(init=False, repr=False)
    free_b: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        a = check_range("AllocationQP", "a", self.a, gt=0.0, unit="m")
        b = check_range("AllocationQP", "b", self.b, gt=0.0, unit="m")
        try:
            wx, wpsi = self.weights
        except (TypeError, ValueError):
            raise ParameterError(
                f"AllocationQP.weights = {self.weights!r}: expected (w_X, w_psi)"
            ) from None
        wx = check_range("AllocationQP", "weights[0] (w_X)", wx, gt=0.0, unit="1/N")
        wpsi = check_range("AllocationQP", "weights[1] (w_psi)", wpsi, gt=0.0, unit="1/(N m)")
        eps = check_range("AllocationQP", "regularization", self.regularization, gt=0.0)
        set_ = object.__setattr__
        set_(self, "a", a)
        set_(self, "b", b)
        set_(self, "weights", (wx, wpsi))
        set_(self, "regularization", eps)
        set_(self, "wx2", wx * wx)
        set_(self, "wpsi2_b", wpsi * wpsi * b)
        set_(self, "alpha", wx * wx + wpsi * wpsi * b * b)
        set_(self, "beta", wx * wx - wpsi * wpsi * b * b)
        # The unconstrained optimum has x_1 = x_2 = x_R and x_3 = x_4 = x_L, with
        # (eps + 2 alpha) x_R + 2 beta x_L = c_R and 2 beta x_R + (eps + 2 alpha) x_L = c_L.
        a11 = eps + 2.0 * self.alpha
        b2 = 2.0 * self.beta
        det = a11 * a11 - b2 * b2  # > 0: eps > 0 and alpha > |beta|
        set_(self, "free_a", a11 / det)
        set_(self, "free_b", b2 / det)

    @classmethod
    def for_vehicle(
        cls,
        vehicle: VehicleParams,
        weights: Sequence[float] | None = None,
        regularization: float = DEFAULT_REGULARIZATION,
    ) -> AllocationQP:
        """The QP for ``vehicle``'s geometry; ``weights=None`` is :func:`default_weights`."""
        w = default_weights(vehicle) if weights is None else weights
        try:
            wt = tuple(w)
        except TypeError:
            raise ParameterError(
                f"AllocationQP.weights = {weights!r}: expected (w_X, w_psi)"
            ) from None
        return cls(a=vehicle.a, b=vehicle.b, weights=wt, regularization=regularization)  # type: ignore[arg-type]

    # -- standard-form data ---------------------------------------------------------------

    @property
    def A_t(self) -> NDArray[np.float64]:
        """(2, 4) Eq. 17 (:func:`~qprover.physics.wrench.traction_map`)."""
        return traction_map(self.b)

    @property
    def A_l(self) -> NDArray[np.float64]:
        """(2, 4) Eq. 18 as corrected (:func:`~qprover.physics.wrench.lateral_map`)."""
        return lateral_map(self.a)

    @property
    def W(self) -> NDArray[np.float64]:
        """(2, 2) ``diag(w_X, w_psi)``."""
        return np.diag(self.weights)

    def hessian(self) -> NDArray[np.float64]:
        """(4, 4) ``P = 2 (A_t' W^2 A_t + eps I)`` [1/N^2]."""
        al, be, eps = self.alpha, self.beta, self.regularization
        return 2.0 * np.array(
            [
                [al + eps, al, be, be],
                [al, al + eps, be, be],
                [be, be, al + eps, al],
                [be, be, al, al + eps],
            ]
        )

    def side_targets(self, t_x: float, t_psi: float) -> tuple[float, float]:
        """``(c_R, c_L)``: the rows of ``A_t' W^2 t`` for a right and a left wheel."""
        return (self.wx2 * t_x + self.wpsi2_b * t_psi, self.wx2 * t_x - self.wpsi2_b * t_psi)

    def linear_term(self, t_x: float, t_psi: float) -> NDArray[np.float64]:
        """(4,) ``q = -2 A_t' W^2 t``."""
        c_r, c_l = self.side_targets(t_x, t_psi)
        return np.array([-2.0 * c_r, -2.0 * c_r, -2.0 * c_l, -2.0 * c_l])

    def interior_optimum(self, t_x: float, t_psi: float) -> tuple[float, float]:
        """``(x_R, x_L)`` [N]: the unconstrained optimum, in closed form.

        Wheels 1, 2 get x_R and wheels 3, 4 get x_L. When these lie inside the bounds
        they are the QP's optimum (a convex objective's unconstrained minimiser that
        is feasible is the constrained one), so :class:`~qprover.allocation.qp.SaturatedQP`
        returns them without calling its back end.
        """
        c_r, c_l = self.side_targets(t_x, t_psi)
        return (self.free_a * c_r - self.free_b * c_l, self.free_a * c_l - self.free_b * c_r)

    def target(self, wrench: ArrayLike, lateral: ArrayLike) -> NDArray[np.float64]:
        """(2,) ``t = F* - A_l F_l`` [N, N m] (Eq. 19)."""
        fx, mz = np.asarray(wrench, dtype=float).tolist()
        f1, f2, f3, f4 = np.asarray(lateral, dtype=float).tolist()
        return np.array([fx, mz - lateral_moment(self.a, f1, f2, f3, f4)])

    # -- evaluation (tests, diagnostics) ---------------------------------------------------

    def objective(self, x: ArrayLike, target: ArrayLike) -> float:
        """``||W (A_t x - t)||^2 + eps ||x||^2`` [dimensionless]."""
        xv = np.asarray(x, dtype=float)
        r = self.W @ (self.A_t @ xv - np.asarray(target, dtype=float))
        return float(r @ r + self.regularization * (xv @ xv))

    def weighted_residual(self, x: ArrayLike, target: ArrayLike) -> float:
        """``||W (A_t x - t)||`` [dimensionless]: how far the delivered wrench is from
        the request, in the weights' metric."""
        xv = np.asarray(x, dtype=float)
        r = self.W @ (self.A_t @ xv - np.asarray(target, dtype=float))
        return float(np.sqrt(r @ r))

    def ridge_solution(self, target: ArrayLike) -> NDArray[np.float64]:
        """The unconstrained optimum ``(A_t' W^2 A_t + eps I)^-1 A_t' W^2 t`` (4,) [N].

        A generic float solve of the 4 x 4 system: accurate to about
        ``1e-16 cond(P) |x|`` (cond(P) ~ 4 max(w_X, w_psi b)^2 / eps), enough for
        diagnostics; ``qp-exact`` is the accurate path.
        """
        tv = np.asarray(target, dtype=float)
        return np.asarray(
            np.linalg.solve(self.hessian(), -self.linear_term(float(tv[0]), float(tv[1]))),
            dtype=float,
        )
