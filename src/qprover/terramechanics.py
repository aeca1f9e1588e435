"""Wheel-soil interaction: Bekker-Wong pressure-sinkage and Janosi-Hanamoto shear.

Implements the paper's Eqs. 1-6 as corrected in ``docs/theory.md``:

* Eq. 1, slip rate: one formula over all of R^2, ``s = (R w - v) / max(|R w|, |v|)``,
  regularised below :data:`SLIP_SPEED_FLOOR`.
* Eq. 2, normal force against sinkage, solved for the sinkage with a bracketed root
  finder because ``r = min(w_w, l(z))`` has no closed-form inverse.
* Eq. 3, drawbar pull ``DP = F_t - R_r``.
* Eq. 4, compaction rolling resistance.
* Eq. 5, traction, with the odd extension in s and a series branch near s = 0.
* Eq. 6, lateral force, with the corrected sign ``-sign(d_l)(1 - exp(-|d_l|/d_ls))``.

The soil and the wheel (:class:`Soil`, :class:`Wheel`, the presets) live in
:mod:`qprover.soil`, and the Wong-Reece wheel in :mod:`qprover.wong_reece`; both are
re-exported here, so that ``from qprover.terramechanics import Soil, WongReece`` works.

Two layers:

* :class:`ContactModel` is the public, validated, vectorised API (numbers or arrays).
* :class:`ContactPatch` holds everything that depends only on the soil, the wheel and
  the normal load (sinkage, contact length, F_m, F_tmax, ...). It is computed once per
  load and cached; its methods take and return plain floats and are the hot path used
  four times per control step (``docs/results.md``, *Speed*).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

from .errors import ParameterError
from .physics import (
    bekker_normal_force,
    compaction_resistance,
    contact_length,
    invert_shear_fraction,
    janosi_traction,
    lateral_force,
    max_shear_force,
    slip,
)
from .soil import Soil, SoilPreset, Wheel, get_preset, preset_names, presets
from .validation import as_finite_array, check_finite, check_instance, check_range
from .wong_reece import WongReece, WongReeceSolution

__all__ = [
    "SLIP_SPEED_FLOOR",
    "ContactModel",
    "ContactPatch",
    "Soil",
    "SoilPreset",
    "Wheel",
    "WongReece",
    "WongReeceSolution",
    "get_preset",
    "preset_names",
    "presets",
    "slip_ratio",
]

#: Speed below which the slip denominator is floored [m/s]. ``slip_ratio`` is exact
#: wherever ``max(|v|, |R w|) >= SLIP_SPEED_FLOOR``.
SLIP_SPEED_FLOOR = 0.05

FloatOrArray = float | NDArray[np.float64]


# ---------------------------------------------------------------------------------------
# The cached contact at one load (the equations are the kernels of qprover.physics)
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ContactPatch:
    """The wheel-soil contact at one normal load: all load-dependent constants.

    Built by :meth:`ContactModel.patch`; do not construct by hand. Methods take and
    return plain floats without validation: they are the simulator's and the
    controller's hot path.

    Attributes
    ----------
    Fn : float
        Normal load [N].
    z : float
        Static sinkage [m] (Eq. 2 solved for z).
    l : float
        Contact length [m], the chord ``sqrt(D z - z^2)``.
    r : float
        ``min(w_w, l)`` [m], the plate size in Bekker's pressure law.
    R_r : float
        Compaction rolling resistance [N] (Eq. 4).
    F_m : float
        Maximum shear force ``l w_w c + Fn tan(phi)`` [N] (Eq. 5).
    F_tmax : float
        Traction at full slip ``F_t(1)`` [N].
    l_over_K : float
        ``l / K`` [-]: the shear argument at s = 1.
    mu_ls, d_ls : float
        Lateral friction coefficient [-] and lateral shear modulus [m] (Eq. 6).
    """

    Fn: float
    z: float
    l: float
    r: float
    R_r: float
    F_m: float
    F_tmax: float
    l_over_K: float
    mu_ls: float
    d_ls: float

    @property
    def dp_max(self) -> float:
        """Largest drawbar pull in forward travel ``F_tmax - R_r`` [N]."""
        return self.F_tmax - self.R_r

    def traction(self, s: float) -> float:
        """Raw traction F_t(s) [N] for a slip s in [-1, 1] (Eq. 5, odd extension)."""
        return janosi_traction(s, self.F_m, self.l_over_K)[0]

    def traction_slope(self, s: float) -> float:
        """dF_t/ds [N] at slip s (used by linearisations and stiffness estimates)."""
        return janosi_traction(s, self.F_m, self.l_over_K)[1]

    def slip_for_traction(self, Ft: float) -> float:
        """Slip s in [-1, 1] at which F_t(s) = Ft; +-1 beyond +-F_tmax (Eq. 5 inverted)."""
        a = abs(Ft)
        if a >= self.F_tmax:
            return math.copysign(1.0, Ft) if a > 0.0 else 0.0
        x = invert_shear_fraction(a / self.F_m, self.l_over_K)
        s = x / self.l_over_K
        return s if Ft >= 0.0 else -s

    def lateral_force(self, d_l: float) -> float:
        """Lateral force [N] opposing the lateral displacement d_l [m] (Eq. 6 corrected)."""
        return lateral_force(d_l, self.mu_ls * self.Fn, self.d_ls)


# ---------------------------------------------------------------------------------------
# Public validated, vectorised API
# ---------------------------------------------------------------------------------------


def _check_load(Fn: ArrayLike) -> NDArray[np.float64]:
    arr = as_finite_array("Fn", Fn)
    if np.any(arr < 0.0):
        raise ParameterError(f"Fn = {Fn!r} is negative: expected a normal load Fn >= 0 [N]")
    return arr


def _check_slip(s: ArrayLike) -> NDArray[np.float64]:
    arr = as_finite_array("s", s)
    if np.any(np.abs(arr) > 1.0 + 1e-12):
        raise ParameterError(f"s = {s!r} is out of range: expected a slip -1 <= s <= 1")
    return np.clip(arr, -1.0, 1.0)


_SCALARS = (float, int, np.floating, np.integer)
#: Eq. 2's contact length l(z) over arrays: the physics kernel, elementwise.
_CHORD = np.vectorize(contact_length, otypes=[float])


def _scalar_load(Fn: Any) -> float | None:
    """Fn as a float when it is a valid scalar load (fast path), else None."""
    if isinstance(Fn, _SCALARS) and not isinstance(Fn, bool):
        f = float(Fn)
        if f >= 0.0 and f != math.inf:  # NaN fails f >= 0
            return f
    return None


def _out(arr: NDArray[np.float64], *inputs: Any) -> FloatOrArray:
    """Return a float when every input is a scalar, the array otherwise."""
    if all(np.ndim(x) == 0 for x in inputs):
        return float(arr)
    return arr


class ContactModel:
    """Bekker-Wong / Janosi-Hanamoto model of one wheel on one soil (Eqs. 2-6).

    Every method takes numbers or numpy arrays (broadcast together) and returns a float
    for scalar input, an array of the broadcast shape otherwise. Inputs are validated:
    NaN, inf, negative loads and slips outside [-1, 1] raise
    :class:`~qprover.errors.ParameterError`.

    Parameters
    ----------
    soil : Soil
        Terrain parameters.
    wheel : Wheel
        Wheel geometry.

    Examples
    --------
    >>> from qprover.terramechanics import ContactModel, Soil, Wheel
    >>> cm = ContactModel(Soil.paper_dry_sand(), Wheel.paper())
    >>> round(cm.max_traction(44.145), 1)
    21.6
    """

    __slots__ = ("_cache", "soil", "wheel")

    def __init__(self, soil: Soil, wheel: Wheel) -> None:
        check_instance("ContactModel", "soil", soil, Soil, "a qprover.terramechanics.Soil")
        check_instance("ContactModel", "wheel", wheel, Wheel, "a qprover.terramechanics.Wheel")
        self.soil = soil
        self.wheel = wheel
        self._cache: dict[float, ContactPatch] = {}

    def __repr__(self) -> str:
        return f"ContactModel(soil={self.soil!r}, wheel={self.wheel!r})"

    # -- geometry and pressure-sinkage --------------------------------------------------

    def contact_length(self, z: ArrayLike) -> FloatOrArray:
        """Contact length l(z) = sqrt(D z - z^2) [m] for a sinkage 0 <= z <= R [m]."""
        zz = as_finite_array("z", z)
        if np.any(zz < 0.0) or np.any(zz > self.wheel.radius):
            raise ParameterError(
                f"z = {z!r} is out of range: expected a sinkage 0 <= z <= R = "
                f"{self.wheel.radius:g} [m]"
            )
        return _out(_CHORD(zz, self.wheel.diameter), z)

    def _normal_force_scalar(self, z: float) -> float:
        soil, w = self.soil, self.wheel
        return bekker_normal_force(z, w.diameter, w.width, soil.n, soil.k_c, soil.k_phi)

    def normal_force(self, z: ArrayLike) -> FloatOrArray:
        """Normal force F_n(z) [N] at sinkage z [m] (Eq. 2, r = min(w_w, l(z)))."""
        self.contact_length(z)  # validates z
        zz = np.asarray(z, dtype=float)
        vals = np.vectorize(self._normal_force_scalar, otypes=[float])(zz)
        return _out(vals, z)

    def _sinkage_scalar(self, Fn: float) -> float:
        if Fn == 0.0:
            return 0.0
        R = self.wheel.radius
        f_max = self._normal_force_scalar(R)
        if Fn > f_max:
            raise ParameterError(
                f"Fn = {Fn!r} N sinks the wheel beyond its radius on this soil: expected "
                f"Fn <= {f_max:.6g} N (the load at z = R = {R:g} m)"
            )
        # F_n(z) is continuous and increasing on (0, R]: a bracketed root is unique.
        z = brentq(
            lambda zz: self._normal_force_scalar(zz) - Fn,
            0.0,
            R,
            xtol=1e-300,  # stop on the relative tolerance alone: tiny sinkages too
            rtol=4.0 * np.finfo(float).eps,
            maxiter=500,
        )
        return float(z)

    def sinkage(self, Fn: ArrayLike) -> FloatOrArray:
        """Static sinkage z [m] under a normal load Fn [N] (Eq. 2 solved for z)."""
        arr = _check_load(Fn)
        vals = np.vectorize(lambda f: self.patch(f).z, otypes=[float])(arr)
        return _out(vals, Fn)

    # -- the cached patch ---------------------------------------------------------------

    def patch(self, Fn: float) -> ContactPatch:
        """The contact at normal load Fn [N], computed once per load and cached."""
        key = float(Fn) if isinstance(Fn, float) else check_finite("ContactModel",
                                                                  "patch.Fn", Fn)
        p = self._cache.get(key)
        if p is not None:
            return p
        _check_load(key)
        soil, w = self.soil, self.wheel
        z = self._sinkage_scalar(key)
        l = contact_length(z, w.diameter)
        r = min(w.width, l)
        R_r = compaction_resistance(z, w.diameter, w.width, soil.n, soil.k_c, soil.k_phi)
        F_m = max_shear_force(l, w.width, soil.c, soil.phi, key)
        l_over_K = l / soil.K
        F_tmax = janosi_traction(1.0, F_m, l_over_K)[0]
        p = ContactPatch(
            Fn=key,
            z=z,
            l=l,
            r=r,
            R_r=R_r,
            F_m=F_m,
            F_tmax=F_tmax,
            l_over_K=l_over_K,
            mu_ls=soil.mu_ls,
            d_ls=soil.d_ls,
        )
        if len(self._cache) > 4096:
            self._cache.clear()
        self._cache[key] = p
        return p

    def _per_load(self, Fn: ArrayLike, attr: str) -> FloatOrArray:
        arr = _check_load(Fn)
        vals = np.vectorize(lambda f: getattr(self.patch(f), attr), otypes=[float])(arr)
        return _out(vals, Fn)

    def rolling_resistance(self, Fn: ArrayLike) -> FloatOrArray:
        """Compaction rolling resistance R_r [N] at the sinkage under Fn [N] (Eq. 4)."""
        return self._per_load(Fn, "R_r")

    def max_shear_force(self, Fn: ArrayLike) -> FloatOrArray:
        """F_m = l w_w c + Fn tan(phi) [N] (Eq. 5)."""
        return self._per_load(Fn, "F_m")

    def max_traction(self, Fn: ArrayLike) -> FloatOrArray:
        """F_tmax = F_t(s = 1) [N]: the largest traction the soil gives (Eq. 5)."""
        return self._per_load(Fn, "F_tmax")

    # -- forces against slip and displacement -------------------------------------------

    def traction(self, s: ArrayLike, Fn: ArrayLike) -> FloatOrArray:
        """Raw traction F_t(s) [N] (Eq. 5, odd extension, series near s = 0).

        ``F_t(s) = sign(s) F_m [1 - K/(|s| l) (1 - exp(-|s| l / K))]``, ``F_t(0) = 0``.
        """
        f = _scalar_load(Fn)
        if f is not None and isinstance(s, _SCALARS) and -1.0 <= s <= 1.0:
            p = self._cache.get(f) or self.patch(f)
            return p.traction(float(s))
        return self._per_patch(ContactPatch.traction, _check_slip(s), s, Fn)

    def traction_slope(self, s: ArrayLike, Fn: ArrayLike) -> FloatOrArray:
        """dF_t/ds [N] at slip s and load Fn."""
        return self._per_patch(ContactPatch.traction_slope, _check_slip(s), s, Fn)

    def _per_patch(self, method: Any, x: NDArray[np.float64], given: ArrayLike,
                   Fn: ArrayLike) -> FloatOrArray:
        """``method(patch(Fn), x)`` element by element over the broadcast of the checked
        values ``x`` and the loads; a float for scalar input (``given`` is ``x`` as the
        caller gave it)."""
        xx, ff = np.broadcast_arrays(x, _check_load(Fn))
        out = np.empty(xx.shape)
        for idx in np.ndindex(xx.shape):
            out[idx] = method(self.patch(float(ff[idx])), float(xx[idx]))
        return _out(out, given, Fn)

    def drawbar_pull(self, s: ArrayLike, Fn: ArrayLike) -> FloatOrArray:
        """Drawbar pull DP = F_t(s) - R_r [N] in forward travel (Eq. 3)."""
        return self.traction(s, Fn) - self.rolling_resistance(Fn)  # type: ignore[operator]

    def lateral_force(self, d_l: ArrayLike, Fn: ArrayLike) -> FloatOrArray:
        """Lateral force [N] at lateral displacement d_l [m] (Eq. 6 as corrected).

        ``F_l = -sign(d_l) mu_ls (1 - exp(-|d_l| / d_ls)) Fn``: it opposes d_l and is
        bounded by ``mu_ls Fn``.
        """
        dd = as_finite_array("d_l", d_l)
        ff = _check_load(Fn)
        soil = self.soil
        vals = _lateral_force_v(dd, soil.mu_ls * ff, soil.d_ls)
        return _out(np.asarray(vals, dtype=float) + 0.0, d_l, Fn)

    def slip_for_traction(self, Ft: ArrayLike, Fn: ArrayLike) -> FloatOrArray:
        """Slip s in [-1, 1] giving the raw traction Ft [N] (Eq. 5 inverted).

        Returns ``sign(Ft)`` where ``|Ft| >= F_tmax``: the soil cannot give more.
        The inversion is exact to rounding (monotone Newton iteration on the closed
        form, see ``docs/theory.md``), not a general-purpose root finder.
        """
        f = _scalar_load(Fn)
        if f is not None and isinstance(Ft, _SCALARS) and math.isfinite(Ft):
            p = self._cache.get(f) or self.patch(f)
            return p.slip_for_traction(float(Ft))
        return self._per_patch(ContactPatch.slip_for_traction, as_finite_array("Ft", Ft), Ft,
                               Fn)


# ---------------------------------------------------------------------------------------
# Slip rate (Eq. 1, corrected)
# ---------------------------------------------------------------------------------------


def slip_scalar(v: float, R_omega: float, floor: float = SLIP_SPEED_FLOOR) -> float:
    """Unvalidated scalar slip rate: the kernel :func:`qprover.physics.slip` with the
    project's default floor (see :func:`slip_ratio`)."""
    return slip(v, R_omega, floor)

_slip_v = np.vectorize(slip, otypes=[float])
_lateral_force_v = np.vectorize(lateral_force, otypes=[float])


@overload
def slip_ratio(v: float, R_omega: float, *, floor: float = ...) -> float: ...
@overload
def slip_ratio(v: ArrayLike, R_omega: ArrayLike, *, floor: float = ...) -> FloatOrArray: ...


def slip_ratio(v: ArrayLike, R_omega: ArrayLike, *, floor: float = SLIP_SPEED_FLOOR) -> Any:
    """Slip rate s of a wheel (Eq. 1 extended to all of R^2, corrected sign).

    ``s = (R w - v) / max(|R w|, |v|, floor)``, clipped to [-1, 1].

    Above the floor (``max(|v|, |R w|) >= floor``) this is exactly Eq. 1 as corrected:
    Eq. 1's first branch ``1 - v/(R w)`` for ``R w >= v > 0`` and ``R w / v - 1`` (< 0,
    skid) for ``v > R w > 0``. Below it the denominator is held at ``floor`` so that s
    is continuous everywhere, finite at (0, 0), odd under ``(v, R w) -> (-v, -R w)``,
    and of the sign of ``R w - v``.

    Parameters
    ----------
    v : float or array
        Longitudinal speed of the wheel centre over the ground [m/s].
    R_omega : float or array
        Rim speed R * omega [m/s].
    floor : float
        Speed floor of the denominator [m/s], ``0 < floor <= 0.05`` keeps the function
        exact wherever ``max(|v|, |R w|) >= 0.05``.

    Returns
    -------
    float or ndarray
        The slip rate in [-1, 1], of the broadcast shape.
    """
    if type(v) is float and type(R_omega) is float:
        if math.isfinite(v) and math.isfinite(R_omega) and floor > 0.0:
            return slip_scalar(v, R_omega, floor)
    check_range("slip_ratio", "floor", floor, gt=0.0, unit="m/s")
    vv = as_finite_array("v", v)
    rw = as_finite_array("R_omega", R_omega)
    s = _slip_v(vv, rw, floor)
    return _out(np.asarray(s, dtype=float), v, R_omega)
