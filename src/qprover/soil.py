"""The soil and the wheel of the wheel-soil model, and the built-in soil presets.

* :class:`Soil`: the Bekker-Wong pressure-sinkage and Janosi-Hanamoto shear parameters
  of Eqs. 2-6 (Table I's names), with the lateral law of Eq. 6 (``mu_ls``, ``d_ls``);
* :class:`Wheel`: a rigid wheel's radius and width;
* the presets: the paper's dry sand and Wong's Table 2.3 soils (:func:`get_preset`).

The two models that use them, :class:`~qprover.terramechanics.ContactModel` (the
paper's) and :class:`~qprover.wong_reece.WongReece`, import them from here;
:mod:`qprover.terramechanics` re-exports every name.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from .errors import ParameterError
from .registry import did_you_mean
from .validation import FieldSpec, check_fields, check_range, replace_fields

__all__ = ["Soil", "SoilPreset", "Wheel", "get_preset", "preset_names", "presets"]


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
            f"soil preset {name!r} is unknown{did_you_mean(str(name), preset_names())}: "
            f"expected one of {preset_names()}"
        ) from None
