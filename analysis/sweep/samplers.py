"""Samplers of a sweep: where in the space of scenario key paths the runs go.

A *parameter* is a scenario key path (as for ``--set``) and a distribution
(:func:`parse_parameter`):

* ``{ uniform = [lo, hi] }``;
* ``{ loguniform = [lo, hi] }`` with ``0 < lo < hi``;
* ``{ normal = [mean, sd] }`` with optional ``bounds = [lo, hi]``, truncated to the
  bounds and to the values the scenario accepts at that path (its schema's
  ``gt/ge/lt/le`` and :class:`qprover.terramechanics.Soil`'s ranges);
* ``{ choice = [a, b, ...] }`` (equally likely);
* ``{ scale = [lo, hi] }``: the base scenario's value at that path times a uniform
  factor.

A design is drawn on the unit cube, then mapped through each distribution's quantile
function, so that every sampler serves every distribution:

* ``"random"``: independent uniforms (:class:`numpy.random.Generator`);
* ``"sobol"``: scrambled Sobol' points (:class:`scipy.stats.qmc.Sobol`);
* ``"lhs"``: a Latin hypercube (:class:`scipy.stats.qmc.LatinHypercube`);
* :func:`saltelli_unit`: the Saltelli design of SALib (``N (D + 2)`` points, first
  order and total indices), for Sobol' indices;
* :func:`grid_design`: the full factorial of given axes (the stability map).

Every design is a function of ``(n, d, seed)`` alone: the same seed gives the same
points, and a study runs sample ``i`` with every stack (a paired design).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from itertools import product
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qprover.errors import QproverError

__all__ = [
    "DISTRIBUTIONS",
    "SAMPLERS",
    "Parameter",
    "SamplerError",
    "grid_design",
    "parse_parameter",
    "saltelli_blocks",
    "saltelli_unit",
    "to_override",
    "unit_design",
    "valid_bounds",
]

#: The distribution names of :func:`parse_parameter`.
DISTRIBUTIONS = ("uniform", "loguniform", "normal", "choice", "scale")
#: The unit-cube samplers of :func:`unit_design`.
SAMPLERS = ("random", "sobol", "lhs")

# Soil's ranges (qprover.terramechanics.Soil.__post_init__): (lo, lo_open, hi, hi_open).
_SOIL_RANGES: dict[str, tuple[float, bool, float, bool]] = {
    "n": (0.0, True, math.inf, True), "k_c": (0.0, False, math.inf, True),
    "k_phi": (0.0, True, math.inf, True), "c": (0.0, False, math.inf, True),
    "phi": (0.0, True, math.pi / 2, True), "K": (0.0, True, math.inf, True),
    "mu_ls": (0.0, False, math.inf, True), "d_ls": (0.0, True, math.inf, True),
}

# Quantiles of a normal are taken at u in [_EPS, 1 - _EPS] (finite values).
_EPS = 1e-12


class SamplerError(QproverError, ValueError):
    """A parameter's distribution is invalid (the message names the key path)."""


def valid_bounds(path: str) -> tuple[float, float]:
    """The interval of values a scenario accepts at ``path`` (``(-inf, inf)`` if unknown).

    Read from the :class:`planar_sim.scenario.Scenario` schema (``Field(gt=..., ...)``)
    and, for a soil field, from :class:`qprover.terramechanics.Soil`'s ranges. An open
    end is returned as is (the truncated normal never draws it).
    """
    from pydantic import BaseModel

    from planar_sim.scenario import Scenario, SoilSpec

    model: Any = Scenario
    parts = path.split(".")
    lo, hi = -math.inf, math.inf
    for i, part in enumerate(parts):
        fields = getattr(model, "model_fields", {})
        if part not in fields:
            if part.isdigit():  # a list index (terrain.patches.0.soil)
                continue
            return lo, hi
        info = fields[part]
        if i == len(parts) - 1:
            if model is SoilSpec and part in _SOIL_RANGES:
                a, _, b, _ = _SOIL_RANGES[part]
                lo, hi = max(lo, a), min(hi, b)
            for m in info.metadata:
                for attr, side in (("gt", "lo"), ("ge", "lo"), ("lt", "hi"), ("le", "hi")):
                    v = getattr(m, attr, None)
                    if v is not None:
                        if side == "lo":
                            lo = max(lo, float(v))
                        else:
                            hi = min(hi, float(v))
            return lo, hi
        ann = info.annotation
        nxt = None
        for cand in (ann, *getattr(ann, "__args__", ())):
            inner = getattr(cand, "__args__", None)
            for c in (cand, *(inner or ())):
                if isinstance(c, type) and issubclass(c, BaseModel):
                    nxt = c
                    break
            if nxt is not None:
                break
        if nxt is None:
            return lo, hi
        model = nxt
    return lo, hi


@dataclass(frozen=True)
class Parameter:
    """One sampled key path and its distribution.

    Attributes
    ----------
    path : str
        The scenario key path (``terrain.soil.phi``).
    kind : str
        One of :data:`DISTRIBUTIONS`.
    args : tuple
        The distribution's numbers (or the choices).
    bounds : tuple of float
        Truncation of a normal (``(-inf, inf)`` otherwise).
    base : float or None
        The base value of a ``scale`` parameter.
    """

    path: str
    kind: str
    args: tuple[Any, ...]
    bounds: tuple[float, float] = (-math.inf, math.inf)
    base: float | None = None

    @property
    def numeric(self) -> bool:
        """Its values are numbers (every kind but a choice of strings)."""
        return self.kind != "choice" or all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in self.args)

    @property
    def dtype(self) -> str:
        """The pandas dtype of its column."""
        if self.kind != "choice":
            return "float64"
        if all(isinstance(v, bool) for v in self.args):
            return "boolean"
        if all(isinstance(v, int) and not isinstance(v, bool) for v in self.args):
            return "Int64"
        return "float64" if self.numeric else "string"

    def from_unit(self, u: NDArray[np.float64]) -> list[Any]:
        """Map points of [0, 1] to values (Python scalars) by the quantile function."""
        u = np.asarray(u, dtype=float)
        if self.kind == "uniform":
            lo, hi = self.args
            x = lo + u * (hi - lo)
        elif self.kind == "loguniform":
            lo, hi = self.args
            x = np.exp(math.log(lo) + u * (math.log(hi) - math.log(lo)))
        elif self.kind == "scale":
            lo, hi = self.args
            assert self.base is not None
            x = self.base * (lo + u * (hi - lo))
        elif self.kind == "normal":
            from scipy.stats import truncnorm

            mu, sd = self.args
            a, b = ((self.bounds[0] - mu) / sd, (self.bounds[1] - mu) / sd)
            x = truncnorm.ppf(np.clip(u, _EPS, 1.0 - _EPS), a, b, loc=mu, scale=sd)
        else:  # choice
            k = len(self.args)
            idx = np.minimum((u * k).astype(int), k - 1)
            return [self.args[i] for i in idx]
        return [float(v) for v in x]


def _numbers(path: str, kind: str, value: Any, n: int = 2) -> tuple[float, ...]:
    where = f'parameters."{path}".{kind}'
    if (not isinstance(value, list) or len(value) != n
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)):
        raise SamplerError(f"{where} = {value!r}: expected a list of {n} numbers")
    out = tuple(float(v) for v in value)
    if not all(math.isfinite(v) for v in out):
        raise SamplerError(f"{where} = {value!r}: expected finite numbers")
    return out


def parse_parameter(path: str, spec: Any, base_value: Any = None) -> Parameter:
    """A :class:`Parameter` from its TOML table (see the module docstring).

    Parameters
    ----------
    path : str
        The key path.
    spec : mapping
        ``{uniform = [lo, hi]}``, ... (one distribution, and ``bounds`` for a normal).
    base_value : float, optional
        The base scenario's value at ``path`` (needed by ``scale``).

    Raises
    ------
    SamplerError
        Naming ``parameters."<path>"`` and what is wrong.
    """
    where = f'parameters."{path}"'
    if not path or any(not p for p in path.split(".")):
        raise SamplerError(f"{where}: expected a key path like terrain.soil.phi")
    if not isinstance(spec, Mapping):
        raise SamplerError(f"{where} = {spec!r}: expected a table like "
                           "{ uniform = [lo, hi] }")
    kinds = [k for k in spec if k in DISTRIBUTIONS]
    extra = [k for k in spec if k not in DISTRIBUTIONS and k != "bounds"]
    if extra:
        raise SamplerError(f"{where}.{extra[0]}: unknown key: expected one of "
                           f"{list(DISTRIBUTIONS)} (and bounds for a normal)")
    if len(kinds) != 1:
        raise SamplerError(f"{where} = {dict(spec)!r}: expected exactly one distribution "
                           f"of {list(DISTRIBUTIONS)}")
    kind = kinds[0]
    value = spec[kind]
    if "bounds" in spec and kind != "normal":
        raise SamplerError(f"{where}.bounds: only a normal takes bounds")
    if kind == "choice":
        if not isinstance(value, list) or not value:
            raise SamplerError(f"{where}.choice = {value!r}: expected a non-empty list")
        if len({repr(v) for v in value}) != len(value):
            raise SamplerError(f"{where}.choice = {value!r}: values repeat")
        if any(isinstance(v, dict | list) for v in value):
            raise SamplerError(f"{where}.choice = {value!r}: expected plain values")
        return Parameter(path, kind, tuple(value))
    lo, hi = _numbers(path, kind, value)
    if kind == "normal":
        sd = hi
        if not sd > 0:
            raise SamplerError(f"{where}.normal = {value!r}: expected [mean, sd] with sd > 0")
        blo, bhi = valid_bounds(path)
        if "bounds" in spec:
            b = _numbers(path, "bounds", spec["bounds"])
            if not b[0] < b[1]:
                raise SamplerError(f"{where}.bounds = {spec['bounds']!r}: expected lo < hi")
            blo, bhi = max(blo, b[0]), min(bhi, b[1])
        if not blo < bhi:
            raise SamplerError(f"{where}.bounds: the bounds and the valid values "
                               f"[{blo:g}, {bhi:g}] do not overlap")
        return Parameter(path, kind, (lo, sd), bounds=(blo, bhi))
    if not lo < hi:
        raise SamplerError(f"{where}.{kind} = {value!r}: expected lo < hi")
    if kind == "loguniform" and not lo > 0:
        raise SamplerError(f"{where}.loguniform = {value!r}: expected 0 < lo < hi")
    if kind == "scale":
        if not (isinstance(base_value, int | float) and not isinstance(base_value, bool)
                and math.isfinite(base_value)):
            raise SamplerError(f"{where}.scale: the base scenario has no number at "
                               f"{path} (found {base_value!r})")
        return Parameter(path, kind, (lo, hi), base=float(base_value))
    return Parameter(path, kind, (lo, hi))


def unit_design(sampler: str, n: int, d: int, seed: int) -> NDArray[np.float64]:
    """``n`` points of the unit cube ``[0, 1)^d`` drawn by ``sampler`` (seeded).

    Raises
    ------
    SamplerError
        For an unknown sampler, or a Sobol' ``n`` that is not a power of two.
    """
    if sampler == "random":
        return np.random.default_rng(seed).random((n, d))
    from scipy.stats import qmc

    if sampler == "sobol":
        if n & (n - 1):
            raise SamplerError(f"samples = {n}: a Sobol' design needs a power of two")
        return qmc.Sobol(d, scramble=True, seed=seed).random_base2(int(math.log2(n)))
    if sampler == "lhs":
        return qmc.LatinHypercube(d, seed=seed).random(n)
    raise SamplerError(f"sampler = {sampler!r}: expected one of {list(SAMPLERS)}")


def saltelli_unit(n: int, d: int, seed: int) -> NDArray[np.float64]:
    """SALib's Saltelli design on the unit cube: ``n (d + 2)`` points (first-order and
    total indices; no second order). ``n`` must be a power of two.

    Rows come in groups of ``d + 2``: A, AB_1 ... AB_d, B (:func:`saltelli_blocks`).
    """
    import warnings

    from SALib.sample import sobol as salib_sobol

    if n < 2 or n & (n - 1):
        raise SamplerError(f"samples = {n}: a Saltelli design needs a power of two >= 2")
    problem = {"num_vars": d, "names": [f"x{i}" for i in range(d)],
               "bounds": [[0.0, 1.0]] * d}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return np.asarray(salib_sobol.sample(problem, n, calc_second_order=False,
                                             scramble=True, seed=seed), dtype=float)


def saltelli_blocks(n: int, d: int) -> list[str]:
    """The block of each row of :func:`saltelli_unit`: ``"A"``, ``"AB1"``..., ``"B"``."""
    one = ["A", *(f"AB{j + 1}" for j in range(d)), "B"]
    return one * n


def grid_design(axes: Mapping[str, Sequence[Any]]) -> list[dict[str, Any]]:
    """The full factorial of ``axes``: one dict per point, the last axis fastest."""
    names = list(axes)
    return [dict(zip(names, vals, strict=True)) for vals in product(*(axes[n] for n in names))]


def to_override(path: str, value: Any) -> str:
    """``path=value`` as ``--set`` reads it back to the same value (floats by repr)."""
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, float):
        text = repr(value)
        if "inf" in text or "nan" in text:
            raise SamplerError(f"{path} = {value!r}: not a finite number")
        if "." not in text and "e" not in text:
            text += ".0"
    elif isinstance(value, int):
        text = str(value)
    elif isinstance(value, str):
        text = '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    else:
        raise SamplerError(f"{path} = {value!r}: expected a number, a bool or a string")
    return f"{path}={text}"
