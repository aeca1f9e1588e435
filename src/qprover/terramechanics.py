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

Two layers:

* :class:`ContactModel` is the public, validated, vectorised API (numbers or arrays).
* :class:`ContactPatch` holds everything that depends only on the soil, the wheel and
  the normal load (sinkage, contact length, F_m, F_tmax, ...). It is computed once per
  load and cached; its methods take and return plain floats and are the hot path used
  four times per control step (``docs/results.md``, *Speed*).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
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
from .validation import (
    FieldSpec,
    as_finite_array,
    check_fields,
    check_instance,
    check_range,
    replace_fields,
)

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
# Parameters
# ---------------------------------------------------------------------------------------


#: The bounds and units of :class:`Soil`'s fields (its check, and the checks of phi and
#: K that come before tan(phi) and the ratios are formed).
_SOIL_FIELDS: FieldSpec = {
    "n": dict(gt=0.0, unit="-"),
    "k_c": dict(ge=0.0, unit="N/m^(n+1)"),
    "k_phi": dict(gt=0.0, unit="N/m^(n+2)"),
    "c": dict(ge=0.0, unit="Pa"),
    "phi": dict(gt=0.0, lt=math.pi / 2, unit="rad"),
    "K": dict(gt=0.0, unit="m"),
    "mu_ls": dict(ge=0.0, unit="-"),
    "d_ls": dict(gt=0.0, unit="m"),
}


@dataclass(frozen=True)
class Soil:
    """Terrain parameters of the Bekker-Wong / Janosi-Hanamoto model (SI units).

    Parameters
    ----------
    n : float
        Sinkage exponent [-], ``n > 0``.
    k_c : float
        Cohesive modulus of deformation [N/m^(n+1)], ``k_c >= 0``.
    k_phi : float
        Frictional modulus of deformation [N/m^(n+2)], ``k_phi > 0``.
    c : float
        Cohesion [Pa], ``c >= 0``.
    phi : float
        Internal friction angle [rad], ``0 < phi < pi/2``.
    K : float
        Shear deformation modulus [m], ``K > 0``.
    mu_ls : float
        Saturated lateral friction coefficient of Eq. 6 [-], ``mu_ls >= 0``.
    d_ls : float
        Lateral shear displacement modulus of Eq. 6 [m], ``d_ls > 0``.

    Raises
    ------
    ParameterError
        (a ``ValueError``) naming the field, the value and the allowed range.
    """

    n: float
    k_c: float
    k_phi: float
    c: float
    phi: float
    K: float
    mu_ls: float
    d_ls: float

    def __post_init__(self) -> None:
        check_fields(self, _SOIL_FIELDS)

    @classmethod
    def from_bekker(
        cls,
        *,
        n: float,
        k_c: float,
        k_phi: float,
        c: float,
        phi: float,
        K: float,
        mu_ls: float | None = None,
        d_ls: float | None = None,
    ) -> Soil:
        """Build a soil with the project's lateral defaults ``mu_ls = tan(phi)``, ``d_ls = K``.

        Parameters are as in :class:`Soil`; ``mu_ls`` and ``d_ls`` default to the
        assumptions of ``docs/theory.md``, *Conventions* (the same shear law sideways).
        """
        phi_ok = check_range("Soil", "phi", phi, **_SOIL_FIELDS["phi"])  # before tan(phi)
        return cls(
            n=n,
            k_c=k_c,
            k_phi=k_phi,
            c=c,
            phi=phi,
            K=K,
            mu_ls=math.tan(phi_ok) if mu_ls is None else mu_ls,
            d_ls=K if d_ls is None else d_ls,
        )

    @classmethod
    def paper_dry_sand(cls) -> Soil:
        """The paper's dry sand (Table I), with ``mu_ls = tan(phi)`` and ``d_ls = K``.

        ``mu_ls`` and ``d_ls`` are not in Table I; they are the documented assumptions of
        ``docs/theory.md``, *Conventions*.
        """
        return cls.from_bekker(
            n=0.705, k_c=6940.0, k_phi=505800.0, c=1150.0, phi=math.radians(31.5), K=0.0115
        )

    def replace(self, **changes: Any) -> Soil:
        """Return a copy with some fields changed (validated again), the others as they
        are: see :meth:`override` for the copy whose lateral law follows phi and K."""
        return replace_fields(self, changes)  # type: ignore[no-any-return]

    def override(self, **changes: Any) -> Soil:
        """A copy with some fields changed, the lateral law of Eq. 6 kept in step.

        Unless they are given too, ``mu_ls`` keeps its ratio to ``tan(phi)`` and
        ``d_ls`` its ratio to ``K`` (``docs/theory.md``, *Conventions*): a soil of
        :meth:`from_bekker` (``mu_ls = tan(phi)``, ``d_ls = K``) stays one. This is what
        a scenario's ``[terrain.soil]`` overrides and a robustness study's sampled soils
        do, and what the online estimator's mapping calls
        (:func:`qprover.estimation.mapping.soil_from_contact`). :meth:`replace` changes
        the named fields alone.

        Raises
        ------
        ParameterError
            For an unknown field or a value out of its range (named).
        """
        if "phi" in changes and "mu_ls" not in changes:
            phi = check_range("Soil", "phi", changes["phi"], **_SOIL_FIELDS["phi"])
            changes = {**changes, "mu_ls": self.mu_ls * (math.tan(phi) / math.tan(self.phi))}
        if "K" in changes and "d_ls" not in changes:
            K = check_range("Soil", "K", changes["K"], **_SOIL_FIELDS["K"])
            changes = {**changes, "d_ls": self.d_ls * (K / self.K)}
        return self.replace(**changes)


@dataclass(frozen=True)
class Wheel:
    """A rigid wheel.

    Parameters
    ----------
    radius : float
        Wheel radius R [m], ``0 < R <= 5``.
    width : float
        Wheel width w_w [m], ``0 < w_w <= 5``.
    """

    radius: float
    width: float

    def __post_init__(self) -> None:
        check_fields(self, {k: dict(gt=0.0, le=5.0, unit="m") for k in ("radius", "width")})

    @property
    def diameter(self) -> float:
        """Wheel diameter D = 2R [m]."""
        return 2.0 * self.radius

    @classmethod
    def paper(cls) -> Wheel:
        """The paper's wheel (Table I): R = 0.10 m, w_w = 0.06 m."""
        return cls(radius=0.10, width=0.06)


# ---------------------------------------------------------------------------------------
# Presets (Wong, Theory of Ground Vehicles, Table 2.3)
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SoilPreset:
    """A named soil with its provenance.

    Attributes
    ----------
    name : str
        Identifier used on the command line and in scenarios.
    soil : Soil
        The parameters in SI units.
    source : str
        Where the Bekker parameters come from.
    k_note : str
        Why this shear modulus K was chosen (Wong's Table 2.3 gives none).
    """

    name: str
    soil: Soil
    source: str
    k_note: str


_WONG = "Wong, Theory of Ground Vehicles, Table 2.3"
# Shear moduli K: Wong's Table 2.3 lists none. Wong (Ch. 2.4) quotes K of about 1 cm for
# firm sandy terrain, 2.5 cm for loose sand and loose soils, 0.6 cm for clay at maximum
# compaction and 2.5-5 cm for fresh snow. The choices below follow those ranges.
_K_SAND = (0.0115, "firm sand: the paper's Table I value, inside Wong's ~1 cm for firm sand")
_K_LOAM = (0.025, "loose soil: Wong's ~2.5 cm for loose soils")
_K_CLAY = (0.006, "clay: Wong's ~0.6 cm for clay at maximum compaction")
_K_SNOW = (0.04, "snow: inside Wong's 2.5-5 cm for fresh snow")

# name: (n, k_c [kN/m^(n+1)], k_phi [kN/m^(n+2)], c [kPa], phi [deg], K, source detail)
_WONG_TABLE: dict[str, tuple[float, float, float, float, float, tuple[float, str], str]] = {
    "dry-sand-lll": (1.1, 0.99, 1528.43, 1.04, 28.0, _K_SAND, "Dry sand (LLL), 0 % moisture"),
    "sandy-loam-lll-15": (0.7, 5.27, 1515.04, 1.72, 29.0, _K_LOAM, "Sandy loam (LLL), 15 %"),
    "sandy-loam-lll-22": (0.2, 2.56, 43.12, 1.38, 38.0, _K_LOAM, "Sandy loam (LLL), 22 %"),
    "sandy-loam-michigan-11": (
        0.9, 52.53, 1127.97, 4.83, 20.0, _K_LOAM, "Sandy loam (Michigan), 11 %"),
    "sandy-loam-michigan-23": (
        0.4, 11.42, 808.96, 9.65, 35.0, _K_LOAM, "Sandy loam (Michigan), 23 %"),
    "clayey-soil-thailand-38": (
        0.5, 13.19, 692.15, 4.14, 13.0, _K_CLAY, "Clayey soil (Thailand), 38 %"),
    "clayey-soil-thailand-55": (
        0.7, 16.03, 1262.53, 2.07, 10.0, _K_CLAY, "Clayey soil (Thailand), 55 %"),
    "heavy-clay-wes-25": (0.13, 12.70, 1555.95, 68.95, 34.0, _K_CLAY, "Heavy clay (WES), 25 %"),
    "heavy-clay-wes-40": (0.11, 1.84, 103.27, 20.69, 6.0, _K_CLAY, "Heavy clay (WES), 40 %"),
    "lean-clay-wes-22": (0.2, 16.43, 1724.69, 68.95, 20.0, _K_CLAY, "Lean clay (WES), 22 %"),
    "lean-clay-wes-32": (0.15, 1.52, 119.61, 13.79, 11.0, _K_CLAY, "Lean clay (WES), 32 %"),
    "lete-sand": (0.79, 102.0, 5301.0, 1.3, 31.1, _K_SAND, "LETE sand (Wong)"),
    "upland-sandy-loam": (1.10, 74.6, 2080.0, 3.3, 33.7, _K_LOAM, "Upland sandy loam (Wong), 51 %"),
    "rubicon-sandy-loam": (0.66, 6.9, 752.0, 3.7, 29.8, _K_LOAM, "Rubicon sandy loam (Wong), 43 %"),
    "north-gower-clayey-loam": (
        0.73, 41.6, 2471.0, 6.1, 26.6, _K_CLAY, "North Gower clayey loam (Wong), 46 %"),
    "grenville-loam": (1.01, 0.06, 5880.0, 3.1, 29.8, _K_LOAM, "Grenville loam (Wong), 24 %"),
    "snow-us": (1.6, 4.37, 196.72, 1.03, 19.7, _K_SNOW, "Snow (U.S.)"),
    "snow-sweden": (1.44, 10.55, 66.08, 6.0, 20.7, _K_SNOW, "Snow (Sweden)"),
}


def _build_presets() -> dict[str, SoilPreset]:
    out: dict[str, SoilPreset] = {
        "paper-dry-sand": SoilPreset(
            name="paper-dry-sand",
            soil=Soil.paper_dry_sand(),
            source="The paper's Table I (dry sandy soil after Wong [5])",
            k_note="K = 1.15 cm from Table I; mu_ls = tan(phi), d_ls = K assumed",
        )
    }
    for name, (n, kc, kphi, c, phi_deg, (K, k_note), detail) in _WONG_TABLE.items():
        out[name] = SoilPreset(
            name=name,
            soil=Soil.from_bekker(
                n=n, k_c=kc * 1e3, k_phi=kphi * 1e3, c=c * 1e3, phi=math.radians(phi_deg), K=K
            ),
            source=f"{_WONG}: {detail}",
            k_note=f"K = {K * 100:g} cm ({k_note}); mu_ls = tan(phi), d_ls = K assumed",
        )
    return out


_PRESETS = _build_presets()


def presets() -> Iterator[SoilPreset]:
    """Iterate over the built-in soil presets, the paper's sand first."""
    return iter(_PRESETS.values())


def preset_names() -> list[str]:
    """Names of the built-in soil presets."""
    return list(_PRESETS)


def get_preset(name: str) -> Soil:
    """Return the soil of a named preset.

    Raises
    ------
    ParameterError
        If ``name`` is not a preset; the message lists the valid names.
    """
    try:
        return _PRESETS[name].soil
    except KeyError:
        raise ParameterError(
            f"soil preset {name!r} is unknown: expected one of {preset_names()}"
        ) from None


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
        key = float(Fn)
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


from .wong_reece import WongReece, WongReeceSolution  # noqa: E402
