"""Wong-Reece rigid-wheel model: the validated public API (issue 13).

Normal and shear stress distributed over the contact angle and integrated numerically
(the compiled kernels are in :mod:`qprover.physics.wong_reece`); the sinkage solves
vertical equilibrium ``W(z) = Fn`` at the wheel's load and slip. Also reachable as
``qprover.terramechanics.WongReece``. The model, the choices for skid, rest and the
locked wheel, the lateral force and the validation are in ``docs/wong-reece.md``.

Examples
--------
>>> from qprover.terramechanics import Soil, Wheel, WongReece
>>> wr = WongReece(Soil.paper_dry_sand(), Wheel.paper())
>>> sol = wr.solve(0.2, 44.145)
>>> round(sol.sinkage * 1e3, 2), round(sol.drawbar_pull, 2)
(11.54, 1.69)
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ParameterError
from .physics import wong_reece as _k
from .soil import Soil, Wheel
from .validation import check_range

__all__ = ["WongReece", "WongReeceSolution"]

FloatOrArray = float | NDArray[np.float64]


@dataclass(frozen=True)
class WongReeceSolution:
    """The contact of one wheel at one slip and load (all SI).

    Attributes
    ----------
    slip : float
        Slip s [-] in [-1, 1].
    normal_force : float
        Normal load Fn [N] (the vertical force W reached equals it to ``tol``).
    sinkage : float
        Sinkage z [m].
    entry_angle : float
        theta1 = arccos(1 - z/R) [rad].
    max_stress_angle : float
        theta_m [rad], where the normal stress is largest.
    exit_angle : float
        theta2 = -lambda theta1 [rad].
    drawbar_pull : float
        DP = R b int (tau cos - sigma sin) dtheta [N].
    torque : float
        T = R^2 b int tau dtheta [N m].
    traction : float
        F_t = T / R [N], the rim force (compare the paper's F_t(s)).
    thrust : float
        H = R b int tau cos dtheta [N], the shear part of DP.
    resistance : float
        R_s = R b int sigma sin dtheta [N], the compaction-and-bulldozing part
        (``DP = H - R_s``).
    lateral_capacity : float
        Fy_max = R b int (c + sigma tan phi) dtheta [N], the saturated lateral force.
    vertical_force : float
        W at the solution [N] (the check of W = Fn).
    iterations : int
        Quadrature passes of the sinkage solve.
    """

    slip: float
    normal_force: float
    sinkage: float
    entry_angle: float
    max_stress_angle: float
    exit_angle: float
    drawbar_pull: float
    torque: float
    traction: float
    thrust: float
    resistance: float
    lateral_capacity: float
    vertical_force: float
    iterations: int


def _first(arr: NDArray[np.float64], bad: NDArray[np.bool_]) -> str:
    """The first offending element, and where it is when the input is an array."""
    v = float(arr[bad].flat[0])
    if arr.ndim == 0:
        return repr(v)
    return f"{v!r} (at index {tuple(int(i) for i in np.argwhere(bad)[0])})"


def _finite(name: str, x: Any) -> NDArray[np.float64]:
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {x!r} is not a real number: expected floats") from None
    bad = ~np.isfinite(arr)
    if bad.any():
        raise ParameterError(f"{name} = {_first(arr, bad)} is not finite: expected finite values")
    return arr


def _check_slip(s: Any) -> NDArray[np.float64]:
    arr = _finite("s", s)
    bad = np.abs(arr) > 1.0
    if bad.any():
        raise ParameterError(
            f"s = {_first(arr, bad)} is out of range: expected a slip -1 <= s <= 1 [-]"
        )
    return arr


def _check_load(Fn: Any) -> NDArray[np.float64]:
    arr = _finite("Fn", Fn)
    bad = arr < 0.0
    if bad.any():
        raise ParameterError(
            f"Fn = {_first(arr, bad)} is negative: expected a normal load Fn >= 0 [N]"
        )
    return arr


class WongReece:
    """Wong-Reece model of one rigid wheel on one soil.

    Parameters
    ----------
    soil : Soil
        Terrain (uses n, k_c, k_phi, c, phi, K and d_ls).
    wheel : Wheel
        Radius R [m] and width b [m].
    a0, a1 : float
        ``theta_m = (a0 + a1 s) theta1`` [-], clamped to ``[0, theta1]``;
        ``0 <= a0 <= 1``, ``|a1| <= 1``.
    rear_ratio : float
        lambda of ``theta2 = -lambda theta1`` [-], ``0 <= lambda <= 1``.
    lateral_modulus : float, optional
        K_y of the lateral shear law [m]; defaults to ``soil.d_ls``.
    tol : float
        Relative tolerance of the sinkage solve ``|W - Fn| <= tol Fn`` [-].

    Notes
    -----
    Every method validates its input: NaN, negative loads, slips outside [-1, 1] and a
    load that sinks the wheel past its radius raise
    :class:`~qprover.errors.ParameterError` naming the field and the value.
    """

    def __init__(
        self,
        soil: Soil,
        wheel: Wheel,
        *,
        a0: float = 0.4,
        a1: float = 0.15,
        rear_ratio: float = 0.0,
        lateral_modulus: float | None = None,
        tol: float = 1e-12,
    ) -> None:
        if not isinstance(soil, Soil):
            raise ParameterError(f"soil = {soil!r}: expected a qprover.terramechanics.Soil")
        if not isinstance(wheel, Wheel):
            raise ParameterError(f"wheel = {wheel!r}: expected a qprover.terramechanics.Wheel")
        o = "WongReece"
        self.a0 = check_range(o, "a0", a0, ge=0.0, le=1.0, unit="-")
        self.a1 = check_range(o, "a1", a1, ge=-1.0, le=1.0, unit="-")
        self.rear_ratio = check_range(o, "rear_ratio", rear_ratio, ge=0.0, le=1.0, unit="-")
        ky = soil.d_ls if lateral_modulus is None else lateral_modulus
        self.lateral_modulus = check_range(o, "lateral_modulus", ky, gt=0.0, unit="m")
        self.tol = check_range(o, "tol", tol, gt=0.0, lt=1e-3, unit="-")
        self.soil = soil
        self.wheel = wheel
        self.params = _k.wr_params(
            soil, wheel, a0=self.a0, a1=self.a1, rear_ratio=self.rear_ratio,
            K_y=self.lateral_modulus, tol=self.tol,
        )
        self.params.flags.writeable = False
        self._us, self._ws = _k.gauss_nodes(_k.WR_NODES)

    def __repr__(self) -> str:
        return (
            f"WongReece(soil={self.soil!r}, wheel={self.wheel!r}, a0={self.a0!r}, "
            f"a1={self.a1!r}, rear_ratio={self.rear_ratio!r})"
        )

    # -- scalar core ------------------------------------------------------------------

    def max_load(self, slip: float) -> float:
        """Largest load [N] the soil carries at slip s: W at z = R (theta1 = pi/2).

        It can be zero or negative in deep skid on a weak soil (``snow-sweden`` at
        s = -1: -16 N), where the shear's downward pull outweighs the normal stress:
        :meth:`solve` then says that the soil carries no load at that slip."""
        s = float(_check_slip(slip))
        return float(_k.wr_integrals(s, 0.5 * math.pi, self.params, self._us, self._ws)[0])

    def solve(self, slip: float, Fn: float) -> WongReeceSolution:
        """Sinkage and forces at slip s [-] and normal load Fn [N].

        Raises
        ------
        ParameterError
            For NaN, a slip outside [-1, 1], a negative load, or a load that sinks the
            wheel past its radius (the message gives the largest load at that slip).
        """
        s_arr, f_arr = _check_slip(slip), _check_load(Fn)
        if s_arr.ndim or f_arr.ndim:
            raise ParameterError(
                f"slip = {slip!r}, Fn = {Fn!r}: solve takes scalars; use drawbar_pull, "
                "torque, sinkage or traction for arrays"
            )
        return self._solve(float(s_arr), float(f_arr))

    def _solve(self, s: float, Fn: float) -> WongReeceSolution:
        th, W, DP, T, H, Rs, Fy, thm, _dW, it, status = _k.wr_solve(
            s, Fn, -1.0, self.params, self._us, self._ws
        )
        R = self.wheel.radius
        w_max = self.max_load(s) if status != _k.WR_STATUS_OK else math.inf
        if w_max <= 0.0 and Fn > 0.0:  # the solve then stops sunk or unconverged
            raise ParameterError(
                f"Fn = {Fn!r} N at s = {s!r}: this soil carries no load at this slip "
                f"(W at z = R = {R:g} m is {w_max:.6g} N: the skidding wheel's shear "
                "pulls it down more than the normal stress holds it up)"
            )
        if status == _k.WR_STATUS_SUNK:
            raise ParameterError(
                f"Fn = {Fn!r} N sinks the wheel beyond its radius at s = {s!r}: expected "
                f"Fn <= {w_max:.6g} N (the load at z = R = {R:g} m)"
            )
        if status != _k.WR_STATUS_OK:  # pragma: no cover - not seen in the tests
            raise ParameterError(
                f"Fn = {Fn!r} N at s = {s!r}: the sinkage solve did not converge "
                f"(|W - Fn| = {abs(W - Fn):.3g} N after {it} passes)"
            )
        return WongReeceSolution(
            slip=s, normal_force=Fn, sinkage=R * (1.0 - math.cos(th)), entry_angle=th,
            max_stress_angle=thm, exit_angle=-self.rear_ratio * th, drawbar_pull=DP,
            torque=T, traction=T / R, thrust=H, resistance=Rs, lateral_capacity=Fy,
            vertical_force=W, iterations=it,
        )

    # -- vectorised conveniences ------------------------------------------------------

    def _map(self, s: ArrayLike, Fn: ArrayLike, attr: str) -> FloatOrArray:
        ss, ff = np.broadcast_arrays(_check_slip(s), _check_load(Fn))
        out = np.empty(ss.shape)
        for idx in np.ndindex(ss.shape):
            out[idx] = getattr(self._solve(float(ss[idx]), float(ff[idx])), attr)
        if np.ndim(s) == 0 and np.ndim(Fn) == 0:
            return float(out)
        return out

    def drawbar_pull(self, s: ArrayLike, Fn: ArrayLike) -> FloatOrArray:
        """Drawbar pull DP [N] at slip s [-] and load Fn [N] (broadcast)."""
        return self._map(s, Fn, "drawbar_pull")

    def torque(self, s: ArrayLike, Fn: ArrayLike) -> FloatOrArray:
        """Driving torque T [N m] at slip s [-] and load Fn [N] (broadcast)."""
        return self._map(s, Fn, "torque")

    def sinkage(self, s: ArrayLike, Fn: ArrayLike) -> FloatOrArray:
        """Sinkage z [m] at slip s [-] and load Fn [N] (broadcast)."""
        return self._map(s, Fn, "sinkage")

    def traction(self, s: ArrayLike, Fn: ArrayLike) -> FloatOrArray:
        """Traction F_t = T / R [N] at slip s [-] and load Fn [N] (broadcast)."""
        t = self._map(s, Fn, "torque")
        return t / self.wheel.radius

    def resistance(self, s: ArrayLike, Fn: ArrayLike) -> FloatOrArray:
        """Soil resistance R_s = R b int sigma sin dtheta [N] (broadcast)."""
        return self._map(s, Fn, "resistance")

    def lateral_capacity(self, s: ArrayLike, Fn: ArrayLike) -> FloatOrArray:
        """Saturated lateral force Fy_max = R b int (c + sigma tan phi) dtheta [N]."""
        return self._map(s, Fn, "lateral_capacity")

    def lateral_force(self, d_l: ArrayLike, s: ArrayLike, Fn: ArrayLike) -> FloatOrArray:
        """Lateral force [N] at lateral patch displacement d_l [m], slip s, load Fn [N].

        ``F_y = -sign(d_l) Fy_max(s, Fn) (1 - exp(-|d_l| / K_y))``.
        """
        dd = _finite("d_l", d_l)
        cap = np.asarray(self.lateral_capacity(s, Fn))
        dd, cap = np.broadcast_arrays(dd, cap)
        out = np.empty(dd.shape)
        for idx in np.ndindex(dd.shape):
            out[idx] = _k.wr_lateral_force(float(dd[idx]), float(cap[idx]), self.lateral_modulus)
        if all(np.ndim(x) == 0 for x in (d_l, s, Fn)):
            return float(out)
        return out

    # -- independent reference --------------------------------------------------------

    def reference(self, slip: float, Fn: float, *, epsrel: float = 1e-12) -> dict[str, float]:
        """Slow reference: the issue's equations by ``scipy.integrate.quad`` and ``brentq``.

        Written directly in theta from the issue's formulas, independently of the
        compiled kernels (no change of variable, no shared code); used by the tests and
        the convergence study. Returns a dict with ``sinkage`` [m], ``entry_angle``
        [rad], ``drawbar_pull`` [N], ``torque`` [N m], ``vertical_force`` [N] and
        ``resistance`` [N].
        """
        from scipy.integrate import quad
        from scipy.optimize import brentq

        s = float(_check_slip(slip))
        Fn = float(_check_load(Fn))
        so, R, b = self.soil, self.wheel.radius, self.wheel.width
        keq = so.k_c / b + so.k_phi
        t = math.tan(so.phi)
        kw: dict[str, Any] = dict(epsabs=0.0, epsrel=epsrel, limit=500)

        def integrals(th1: float) -> tuple[float, float, float, float]:
            kap = min(max(self.a0 + self.a1 * s, 0.0), 1.0)
            thm, th2 = kap * th1, -self.rear_ratio * th1

            def sig(th: float) -> float:
                if th >= thm:
                    d = math.cos(th) - math.cos(th1)
                else:
                    d = math.cos(th1 - (th - th2) / (thm - th2) * (th1 - thm)) - math.cos(th1)
                return keq * R**so.n * max(d, 0.0) ** so.n

            def tau(th: float) -> float:
                cap = so.c + sig(th) * t
                if s <= -1.0:
                    return -cap
                rho = 1.0 - s if s >= 0.0 else 1.0 / (1.0 + s)
                j = R * ((th1 - th) - rho * (math.sin(th1) - math.sin(th)))
                return math.copysign(1.0, j) * cap * (-math.expm1(-abs(j) / so.K))

            # In skid j may change sign inside the contact, where tau has a kink in its
            # second derivative: split the quadrature there (root of j by brentq).
            cuts = [th2, thm, th1]
            if -1.0 < s < 0.0:
                rho = 1.0 / (1.0 + s)

                def jfun(th: float) -> float:
                    return (th1 - th) - rho * (math.sin(th1) - math.sin(th))

                if rho * math.cos(th1) < 1.0:
                    top = math.acos(1.0 / rho)  # j is largest there
                    if top > th2 and jfun(th2) < 0.0:
                        cuts.append(brentq(jfun, th2, top, xtol=1e-15))
            cuts = sorted(set(cuts))

            def integ(f: Any) -> float:
                return sum(quad(f, a, b_, **kw)[0] for a, b_ in itertools.pairwise(cuts))

            W = R * b * integ(lambda th: sig(th) * math.cos(th) + tau(th) * math.sin(th))
            H = R * b * integ(lambda th: tau(th) * math.cos(th))
            Rs = R * b * integ(lambda th: sig(th) * math.sin(th))
            T = R * R * b * integ(tau)
            return W, H - Rs, T, Rs

        if Fn == 0.0:
            th1 = 0.0
            W = DP = T = Rs = 0.0
        else:
            th1 = brentq(lambda a: integrals(a)[0] - Fn, 1e-9, 0.5 * math.pi, xtol=1e-15,
                         rtol=1e-14, maxiter=200)
            W, DP, T, Rs = integrals(th1)
        return dict(sinkage=R * (1.0 - math.cos(th1)), entry_angle=th1, drawbar_pull=DP,
                    torque=T, vertical_force=W, resistance=Rs)
