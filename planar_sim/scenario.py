"""Scenarios: a closed-loop experiment described in one TOML file.

A scenario names the vehicle, the true terrain, the controller's soil estimate, the
reference path, the controller stack and its options, the rates, the duration, the
sensor noise and a seed. It is validated with pydantic v2 (unknown keys are errors);
an error names the file, the key path (``controller.gains.k_f``), the value and what
was expected, as :class:`ScenarioError`.

Built-in scenarios ship as package data in ``planar_sim/scenarios/*.toml``.
"""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationError,
    field_validator,
)

from qprover.errors import QproverError

__all__ = [
    "Scenario",
    "ScenarioError",
    "apply_overrides",
    "builtin_names",
    "builtin_text",
    "load_scenario",
    "parse_scenario",
    "scenario_to_toml",
]


class ScenarioError(QproverError, ValueError):
    """A scenario file or override is invalid; the message names file, key path and value."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


class VehicleSpec(_Strict):
    """``[vehicle]``: the paper's rover (Table I) with optional field overrides (SI)."""

    preset: Literal["paper"] = "paper"
    m_c: float | None = Field(None, gt=0, description="chassis mass [kg]")
    m_r: float | None = Field(None, ge=0, description="wheel mass [kg]")
    J: float | None = Field(None, gt=0, description="wheel spin inertia [kg m^2]")
    radius: float | None = Field(None, gt=0, description="wheel radius [m]")
    width: float | None = Field(None, gt=0, description="wheel width [m]")
    a: float | None = Field(None, gt=0, description="half wheelbase [m]")
    b: float | None = Field(None, gt=0, description="half track [m]")
    yaw_inertia: float | None = Field(None, gt=0, description="yaw inertia [kg m^2]")
    torque_limit: float | None = Field(None, gt=0, description="motor torque limit [N m]")

    def overrides(self) -> dict[str, float]:
        return {k: v for k, v in self.model_dump(exclude={"preset"}).items() if v is not None}


class SoilSpec(_Strict):
    """A soil: a preset name plus optional field overrides (SI units, phi in radians)."""

    preset: str = "paper-dry-sand"
    n: float | None = None
    k_c: float | None = None
    k_phi: float | None = None
    c: float | None = None
    phi: float | None = None
    K: float | None = None
    mu_ls: float | None = None
    d_ls: float | None = None

    @field_validator("preset")
    @classmethod
    def _known(cls, v: str) -> str:
        from qprover.terramechanics import preset_names

        if v not in preset_names():
            raise ValueError(f"unknown soil preset {v!r}: expected one of {preset_names()}")
        return v

    def overrides(self) -> dict[str, float]:
        return {k: v for k, v in self.model_dump(exclude={"preset"}).items() if v is not None}


class PatchSpec(_Strict):
    """``[[terrain.patches]]``: a rectangle or polygon of another soil. Later patches win."""

    soil: SoilSpec
    rectangle: tuple[float, float, float, float] | None = Field(
        None, description="(x_min, y_min, x_max, y_max) [m]"
    )
    polygon: list[tuple[float, float]] | None = Field(None, description="vertices (x, y) [m]")

    def model_post_init(self, __context: Any) -> None:
        if (self.rectangle is None) == (self.polygon is None):
            raise ValueError("a patch needs exactly one of 'rectangle' or 'polygon'")
        if self.rectangle is not None:
            x0, y0, x1, y1 = self.rectangle
            if not (x1 > x0 and y1 > y0):
                raise ValueError(f"rectangle {self.rectangle} needs x_max > x_min, y_max > y_min")
        if self.polygon is not None and len(self.polygon) < 3:
            raise ValueError(f"polygon has {len(self.polygon)} vertices: expected at least 3")


class TerrainSpec(_Strict):
    """``[terrain]``: the true soil under the rover, with optional patches."""

    soil: SoilSpec = SoilSpec()
    patches: list[PatchSpec] = []


class ReferenceSpec(_Strict):
    """``[reference]``: a path of ``qprover.trajectory`` and its parameters."""

    model_config = ConfigDict(extra="allow", frozen=True)
    path: str = "right-bend"

    def params(self) -> dict[str, Any]:
        return dict(self.model_extra or {})


class SlipGainsSpec(_Strict):
    """``[controller.slip_gains]``: fixed PI gains, or the loop-shaped design."""

    kp: float = Field(300.0, ge=0, description="proportional gain [N m]")
    ki: float = Field(1000.0, ge=0, description="integral gain [N m / s]")


class LoopShapedSpec(_Strict):
    """``[controller.loopshaped]``: targets of the slip-PI loop-shaping design."""

    crossover_rad_s: float = Field(5.0, gt=0)
    min_phase_margin_deg: float = Field(45.0, gt=0, lt=90)
    max_sensitivity: float = Field(2.0, gt=1)


class ControllerSpec(_Strict):
    """``[controller]``: the stack and its options."""

    stack: str = "model-based/qp"
    rate_hz: float = Field(1000.0, gt=0, le=100000)
    s_max: float = Field(0.9, gt=0, lt=1, description="cap on the desired slip |s*|")
    slip_gains: SlipGainsSpec | Literal["loopshaped"] = SlipGainsSpec()
    loopshaped: LoopShapedSpec = LoopShapedSpec()
    gains: dict[str, float] = Field(default_factory=dict, description="TrackingGains fields")
    allocator: dict[str, Any] = Field(default_factory=dict, description="allocator options")
    options: dict[str, Any] = Field(default_factory=dict, description="other stack options")


class SimulationSpec(_Strict):
    """``[simulation]``: plant rate and options."""

    dt: float = Field(1e-3, gt=0, le=0.05, description="physics step [s]")
    options: dict[str, Any] = Field(default_factory=dict, description="Simulator keywords")


class SensorSpec(_Strict):
    """One sensor's noise: Gaussian sigma, constant bias, quantisation step (SI)."""

    sigma: float = Field(0.0, ge=0)
    bias: float = 0.0
    quantum: float = Field(0.0, ge=0)


class SensorsSpec(_Strict):
    """``[sensors]``: per-sensor noise; all ideal by default."""

    encoders: SensorSpec = SensorSpec()
    ground_velocity: SensorSpec = SensorSpec()
    yaw_rate: SensorSpec = SensorSpec()
    position: SensorSpec = SensorSpec()
    heading: SensorSpec = SensorSpec()


class InitialSpec(_Strict):
    """``[initial]``: the initial state (default: at rest at the path's start pose).

    ``x``, ``y`` [m] and ``psi`` [rad] default to the reference's pose at t = 0.
    """

    x: float | None = None
    y: float | None = None
    psi: float | None = None
    vx: float = 0.0
    vy: float = 0.0
    yaw_rate: float = 0.0
    wheel_speeds: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)


class Scenario(_Strict):
    """A whole closed-loop experiment (see ``docs/user-guide.md`` for every key)."""

    name: str
    description: str = ""
    duration_s: float = Field(gt=0, le=600, description="simulated time [s]")
    seed: int = 0
    vehicle: VehicleSpec = VehicleSpec()
    terrain: TerrainSpec = TerrainSpec()
    estimate: SoilSpec | None = Field(
        None, description="the controller's soil estimate; default: the true terrain soil"
    )
    reference: ReferenceSpec = ReferenceSpec()
    controller: ControllerSpec = ControllerSpec()
    simulation: SimulationSpec = SimulationSpec()
    sensors: SensorsSpec = SensorsSpec()
    initial: InitialSpec = InitialSpec()
    _source: str = PrivateAttr(default="<scenario>")

    @property
    def source(self) -> str:
        """Where the scenario came from (file path or built-in name), for messages."""
        return self._source

    @field_validator("duration_s")
    @classmethod
    def _finite(cls, v: float) -> float:
        if not math.isfinite(v):
            raise ValueError("must be finite")
        return v


# ---------------------------------------------------------------------------------------


def _format_errors(source: str, exc: ValidationError) -> str:
    lines = [f"{source}: invalid scenario"]
    for e in exc.errors():
        path = ".".join(str(p) for p in e["loc"]) or "(top level)"
        value = e.get("input")
        shown = repr(value) if not isinstance(value, dict) else "{...}"
        lines.append(f"  {path} = {shown}: {e['msg']}")
    return "\n".join(lines)


def parse_scenario(data: dict[str, Any], source: str = "<scenario>") -> Scenario:
    """Validate a scenario mapping; raise :class:`ScenarioError` naming ``source``."""
    try:
        sc = Scenario.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(_format_errors(source, exc)) from None
    sc._source = source
    return sc


def builtin_names() -> list[str]:
    """Names of the built-in scenarios (package data)."""
    root = resources.files("planar_sim") / "scenarios"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def builtin_text(name: str) -> str:
    """The TOML text of a built-in scenario."""
    root = resources.files("planar_sim") / "scenarios"
    f = root / f"{name}.toml"
    if not f.is_file():
        raise ScenarioError(f"scenario {name!r} is unknown: expected a file or one of "
                            f"{builtin_names()}")
    return f.read_text(encoding="utf-8")


def _read(name_or_path: str | Path) -> tuple[dict[str, Any], str]:
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        if not p.is_file():
            raise ScenarioError(f"{p}: no such scenario file")
        text, source = p.read_text(encoding="utf-8"), str(p)
    else:
        text, source = builtin_text(str(name_or_path)), f"<builtin {name_or_path}>"
    try:
        return tomllib.loads(text), source
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML: {exc}") from None


def _parse_value(text: str) -> Any:
    """An override value: parsed as a TOML value, else taken as a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(data: dict[str, Any], overrides: list[str], source: str) -> dict[str, Any]:
    """Apply ``key.path=value`` overrides (values parsed as TOML) to a scenario mapping."""
    import copy

    out = copy.deepcopy(data)
    for item in overrides:
        if "=" not in item:
            raise ScenarioError(f"--set {item!r}: expected key.path=value")
        key, raw = item.split("=", 1)
        parts = [k for k in key.strip().split(".") if k]
        if not parts:
            raise ScenarioError(f"--set {item!r}: empty key path")
        node = out
        for k in parts[:-1]:
            nxt = node.setdefault(k, {})
            if not isinstance(nxt, dict):
                raise ScenarioError(f"--set {item!r}: {k!r} is a value, not a table")
            node = nxt
        node[parts[-1]] = _parse_value(raw.strip())
    return out


def load_scenario(name_or_path: str | Path, overrides: list[str] | None = None) -> Scenario:
    """Load a built-in scenario by name, or a TOML file by path, then apply overrides."""
    data, source = _read(name_or_path)
    if overrides:
        data = apply_overrides(data, overrides, source)
        source = f"{source} (with --set overrides)"
    return parse_scenario(data, source)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {v!r} as TOML")


def scenario_to_toml(sc: Scenario) -> str:
    """Write a resolved scenario as TOML (None-valued keys dropped); it loads back equal."""
    data = sc.model_dump(mode="python", exclude_none=True)
    lines: list[str] = []
    tables: list[tuple[str, dict[str, Any]]] = []
    for k, v in data.items():
        if isinstance(v, dict):
            tables.append((k, v))
        else:
            lines.append(f"{k} = {_toml_value(v)}")

    def emit(prefix: str, table: dict[str, Any]) -> None:
        scalars = {k: v for k, v in table.items() if not isinstance(v, dict)}
        subs = {k: v for k, v in table.items() if isinstance(v, dict)}
        lines.append("")
        lines.append(f"[{prefix}]")
        for k, v in scalars.items():
            if isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
                lines.append(f"{k} = {_toml_value(v)}")
            else:
                lines.append(f"{k} = {_toml_value(v)}")
        for k, v in subs.items():
            emit(f"{prefix}.{k}", v)

    for k, v in tables:
        emit(k, v)
    return "\n".join(lines) + "\n"
