"""Scenarios: a closed-loop experiment described in one TOML file.

A scenario names the vehicle, the true terrain, the controller's soil estimate, the
reference path, the controller stack and its options, the rates, the duration, the
sensor noise and a seed. It is validated with pydantic v2 (unknown keys are errors);
an error names the file, the key path (``controller.gains.k_f``), the value and what
was expected, as :class:`ScenarioError`.

Built-in scenarios ship as package data in ``planar_sim/scenarios/*.toml``.
"""

from __future__ import annotations

import copy
import math
import tomllib
from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    Strict,
    ValidationError,
    field_validator,
    model_validator,
)

from qprover.errors import QproverError
from qprover.registry import did_you_mean

__all__ = [
    "MAX_PHYSICS_STEPS",
    "MIN_DT",
    "OWN_STACK_OPTIONS",
    "Real",
    "Scenario",
    "ScenarioError",
    "StackOptionError",
    "Whole",
    "apply_overrides",
    "builtin_names",
    "builtin_text",
    "load_scenario",
    "parse_scenario",
    "scenario_to_toml",
]


class ScenarioError(QproverError, ValueError):
    """A scenario file or override is invalid; the message names file, key path and value."""

    def at(self, source: str) -> ScenarioError:
        """The same error (same type and attributes) with ``source: `` before its message."""
        out = copy.copy(self)
        out.args = (f"{source}: {self}",)
        return out


class StackOptionError(ScenarioError):
    """The stack asked for does not take some option the scenario sets.

    The options of ``[controller.options]`` and ``[controller.allocator]`` (and of the
    tables inside them, such as ``low_speed_allocator_options``) are given to every
    stack the scenario runs; some are one family's (``low_speed`` is the model-based,
    adaptive and predictive stacks', not the baseline's). ``qprover compare`` leaves
    such a stack out and says so.

    Attributes
    ----------
    stack : str
        The stack.
    names : tuple of str
        The options the scenario sets that it does not take.
    """

    def __init__(self, message: str, stack: str = "", names: Sequence[str] = ()) -> None:
        super().__init__(message)
        self.stack = stack
        self.names = tuple(names)

    def __reduce__(self) -> tuple[type, tuple[str, str, tuple[str, ...]]]:
        return (type(self), (str(self), self.stack, self.names))


#: The smallest physics step [s] a scenario may ask for.
MIN_DT = 1e-5
#: The most physics steps (``duration_s / simulation.dt``) a scenario may ask for.
MAX_PHYSICS_STEPS = 10_000_000


#: A number of a scenario: an integer or a float, never text (``"7"``) or a boolean
#: (pydantic's lax mode would convert both silently).
Real = Annotated[float, Strict()]
#: A whole number of a scenario or a study's SPEC: never text, a boolean or a float.
Whole = Annotated[int, Strict()]


class _Strict(BaseModel):
    # allow_inf_nan=False: every float of a scenario must be finite (nan, inf rejected)
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True,
                              allow_inf_nan=False)


class VehicleSpec(_Strict):
    """``[vehicle]``: the paper's rover (Table I) with optional field overrides (SI)."""

    preset: Literal["paper"] = "paper"
    m_c: Real | None = Field(None, gt=0, description="chassis mass [kg]")
    m_r: Real | None = Field(None, ge=0, description="wheel mass [kg]")
    J: Real | None = Field(None, gt=0, description="wheel spin inertia [kg m^2]")
    radius: Real | None = Field(None, gt=0, description="wheel radius [m]")
    width: Real | None = Field(None, gt=0, description="wheel width [m]")
    a: Real | None = Field(None, gt=0, description="half wheelbase [m]")
    b: Real | None = Field(None, gt=0, description="half track [m]")
    yaw_inertia: Real | None = Field(None, gt=0, description="yaw inertia [kg m^2]")
    torque_limit: Real | None = Field(None, gt=0, description="motor torque limit [N m]")

    def overrides(self) -> dict[str, float]:
        return {k: v for k, v in self.model_dump(exclude={"preset"}).items() if v is not None}


class SoilSpec(_Strict):
    """A soil: a preset name plus optional field overrides (SI units, phi in radians)."""

    preset: str = "paper-dry-sand"
    n: Real | None = None
    k_c: Real | None = None
    k_phi: Real | None = None
    c: Real | None = None
    phi: Real | None = None
    K: Real | None = None
    mu_ls: Real | None = None
    d_ls: Real | None = None

    @field_validator("preset")
    @classmethod
    def _known(cls, v: str) -> str:
        from qprover.terramechanics import preset_names

        if v not in preset_names():
            raise ValueError(f"unknown soil preset {v!r}{did_you_mean(v, preset_names())}: "
                             f"expected one of {preset_names()}")
        return v

    def overrides(self) -> dict[str, float]:
        return {k: v for k, v in self.model_dump(exclude={"preset"}).items() if v is not None}


class PatchSpec(_Strict):
    """``[[terrain.patches]]``: a rectangle or polygon of another soil. Later patches win."""

    soil: SoilSpec
    rectangle: tuple[Real, Real, Real, Real] | None = Field(
        None, description="(x_min, y_min, x_max, y_max) [m]"
    )
    polygon: list[tuple[Real, Real]] | None = Field(None, description="vertices (x, y) [m]")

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
    model: Literal["bekker-janosi", "wong-reece"] = Field(
        "bekker-janosi",
        description="the plant's wheel-soil model: the paper's (Eqs. 2-6) or the Wong-Reece "
                    "stress integration (docs/wong-reece.md); the controller keeps the paper's")


class ReferenceSpec(_Strict):
    """``[reference]``: a path of ``qprover.trajectory`` and its parameters."""

    model_config = ConfigDict(extra="allow", frozen=True, allow_inf_nan=False)
    path: str = "right-bend"

    def params(self) -> dict[str, Any]:
        return dict(self.model_extra or {})


class SlipGainsSpec(_Strict):
    """``[controller.slip_gains]``: fixed PI gains, or the loop-shaped design."""

    kp: Real = Field(300.0, ge=0, description="proportional gain [N m]")
    ki: Real = Field(1000.0, ge=0, description="integral gain [N m / s]")


class LoopShapedSpec(_Strict):
    """``[controller.loopshaped]``: targets of the slip-PI loop-shaping design."""

    crossover_rad_s: Real = Field(5.0, gt=0)
    min_phase_margin_deg: Real = Field(45.0, gt=0, lt=90)
    max_sensitivity: Real = Field(2.0, gt=1)


#: The stack options that a scenario sets from keys of its own, and those keys.
OWN_STACK_OPTIONS = {
    "gains": "[controller.gains]",
    "rate_hz": "controller.rate_hz",
    "s_max": "controller.s_max",
    "slip_kp": "[controller.slip_gains]",
    "slip_ki": "[controller.slip_gains]",
    "slip_schedule": 'controller.slip_gains = "loopshaped"',
    "allocator_options": "[controller.allocator]",
    "estimator_options": "[controller.estimator]",
}


class ControllerSpec(_Strict):
    """``[controller]``: the stack and its options."""

    stack: str = "model-based/qp"
    rate_hz: Real = Field(1000.0, gt=0, le=100000)
    s_max: Real = Field(0.9, gt=0, lt=1, description="cap on the desired slip |s*|")
    slip_gains: SlipGainsSpec | Literal["loopshaped"] = SlipGainsSpec()
    loopshaped: LoopShapedSpec = LoopShapedSpec()
    gains: dict[str, Real] = Field(default_factory=dict, description="TrackingGains fields")
    allocator: dict[str, Any] = Field(default_factory=dict, description="allocator options")
    options: dict[str, Any] = Field(default_factory=dict, description="other stack options")
    estimator: dict[str, Any] = Field(
        default_factory=dict,
        description="SoilEstimator options of the adaptive stacks (ignored by the others)")

    @field_validator("options")
    @classmethod
    def _not_the_scenarios_own(cls, v: dict[str, Any]) -> dict[str, Any]:
        """A stack option that the scenario sets from a key of its own is refused in
        ``[controller.options]``: it would clash with that key or be overridden by it."""
        for key in v:
            if key in OWN_STACK_OPTIONS:
                raise ValueError(f"{key!r} is the scenario's own {OWN_STACK_OPTIONS[key]}: "
                                 "set it there, not in [controller.options]")
        return v


class SimulationSpec(_Strict):
    """``[simulation]``: plant rate and options."""

    dt: Real = Field(1e-3, ge=MIN_DT, le=0.05, description="physics step [s]")
    options: dict[str, Any] = Field(default_factory=dict, description="Simulator keywords")


class SensorSpec(_Strict):
    """One sensor's noise: Gaussian sigma, constant bias, quantisation step (SI)."""

    sigma: Real = Field(0.0, ge=0)
    bias: Real = 0.0
    quantum: Real = Field(0.0, ge=0)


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

    x: Real | None = None
    y: Real | None = None
    psi: Real | None = None
    vx: Real = 0.0
    vy: Real = 0.0
    yaw_rate: Real = 0.0
    wheel_speeds: tuple[Real, Real, Real, Real] = (0.0, 0.0, 0.0, 0.0)


class Scenario(_Strict):
    """A whole closed-loop experiment (see ``docs/user-guide.md`` for every key)."""

    name: str
    description: str = ""
    duration_s: Real = Field(gt=0, le=600, description="simulated time [s]")
    seed: Whole = Field(
        0, ge=0, description="seed of the sensor noise (an integer >= 0)")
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

    @model_validator(mode="after")
    def _bounded(self) -> Scenario:
        steps = self.duration_s / self.simulation.dt
        if steps > MAX_PHYSICS_STEPS * (1 + 1e-9):
            raise ValueError(
                f"simulation.dt = {self.simulation.dt!r} with duration_s = {self.duration_s!r} "
                f"is {steps:.3g} physics steps: expected at most {MAX_PHYSICS_STEPS:,} "
                f"(a larger dt or a shorter duration)")
        _check_initial_speeds(self)
        return self


def _check_initial_speeds(sc: Scenario) -> None:
    """The initial speeds must lie inside the simulator's sanity limits (its defaults)."""
    from qprover.vehicle import VehicleParams

    from .simulator import SanityLimits

    lim = SanityLimits()
    init = sc.initial
    speed = math.hypot(init.vx, init.vy)
    if speed >= lim.body_speed:
        raise ValueError(f"initial.vx, initial.vy = {init.vx!r}, {init.vy!r}: the ground speed "
                         f"{speed:g} m/s is beyond the simulator's limit: expected < "
                         f"{lim.body_speed:g} m/s")
    if abs(init.yaw_rate) >= lim.yaw_rate:
        raise ValueError(f"initial.yaw_rate = {init.yaw_rate!r}: expected |yaw_rate| < "
                         f"{lim.yaw_rate:g} rad/s (the simulator's limit)")
    radius = sc.vehicle.radius if sc.vehicle.radius is not None else VehicleParams.paper().radius
    for i, w in enumerate(init.wheel_speeds):
        if abs(w) * radius >= lim.rim_speed:
            raise ValueError(
                f"initial.wheel_speeds.{i} = {w!r}: the rim speed {abs(w) * radius:g} m/s is "
                f"beyond the simulator's limit: expected |omega| < {lim.rim_speed / radius:g} "
                f"rad/s (rim speed < {lim.rim_speed:g} m/s)")


# ---------------------------------------------------------------------------------------


_MODEL_NAMES: set[str] = set()  # names of the spec classes (pydantic's union tags)


def _is_tag(part: object) -> bool:
    """A union branch in a pydantic error location (``SlipGainsSpec``, ``literal[...]``)."""
    if not _MODEL_NAMES:
        _MODEL_NAMES.update(c.__name__ for c in _all_specs(_Strict))
    return isinstance(part, str) and (part in _MODEL_NAMES or "[" in part)


def _all_specs(cls: type) -> list[type]:
    out: list[type] = []
    subs: list[type] = cls.__subclasses__()
    for sub in subs:
        out += [sub, *_all_specs(sub)]
    return out


def _field(loc: tuple[Any, ...]) -> Any:
    """The pydantic FieldInfo at a key path of :class:`Scenario`, or None."""
    model: Any = Scenario
    info = None
    for part in loc:
        fields = getattr(model, "model_fields", None)
        if not isinstance(part, str) or fields is None or part not in fields:
            return None
        info = fields[part]
        ann = info.annotation
        model = next((a for a in getattr(ann, "__args__", (ann,))
                      if isinstance(a, type) and issubclass(a, BaseModel)), None)
    return info


def _expected(e: dict[str, Any]) -> str:
    """What a pydantic error expected, in plain words."""
    kind, ctx, msg = e["type"], e.get("ctx") or {}, e["msg"]
    bounds = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<",
              "less_than_equal": "<="}
    if kind in bounds:
        bound = next(iter(ctx.values()), "?")
        return f"out of range: expected a value {bounds[kind]} {bound}"
    if kind == "finite_number":
        return "not finite: expected a finite number"
    if kind in ("int_type", "int_parsing", "int_from_float"):
        return "expected an integer"
    if kind in ("float_type", "float_parsing"):
        return "expected a number"
    if kind in ("too_long", "too_short"):
        n = ctx.get("max_length") if kind == "too_long" else ctx.get("min_length")
        return f"expected {'at most' if kind == 'too_long' else 'at least'} {n} values, " \
               f"got {ctx.get('actual_length', '?')}"
    if kind == "literal_error":
        return f"expected {ctx.get('expected', msg)}"
    if kind.startswith("value_error"):
        return msg.removeprefix("Value error, ")
    return msg


def _format_errors(source: str, exc: ValidationError) -> str:
    errors = exc.errors()
    # A union (slip_gains: a table or "loopshaped"): keep the branch that matches the
    # kind of value given (a table: the table's errors), without the branch tags.
    tagged: dict[tuple[Any, ...], list[Any]] = {}
    plain: list[Any] = []
    for e in errors:
        loc = tuple(e["loc"])
        tags = [i for i, p in enumerate(loc) if _is_tag(p)]
        if tags:
            tagged.setdefault(loc[:tags[0]], []).append(e)
        else:
            plain.append(e)
    for base, group in tagged.items():
        keep = []
        for e in group:
            loc = tuple(e["loc"])
            tag = loc[len(base)]
            literal = "[" in str(tag)
            if literal and len({str(x["loc"][len(base)]) for x in group}) == 1:
                keep.append({**e, "loc": base})  # only the literal branch failed
            elif not literal:
                keep.append({**e, "loc": base + loc[len(base) + 1:]})
        given = _value_at(errors, base)
        if not isinstance(given, dict):  # a string or number: the literal branch speaks
            names = sorted({str(e["loc"][len(base)]) for e in group
                            if "[" in str(e["loc"][len(base)])})
            lits = ", ".join(n.removeprefix("literal[").removesuffix("]") for n in names)
            keep = [{"type": "union", "loc": base, "input": given, "ctx": {},
                     "msg": f"expected {lits} or a table of values"}]
        plain += keep
    # Tuples of fixed length: "rectangle.2 Field required" -> "rectangle: expected 4 values".
    short: dict[tuple[Any, ...], int] = {}
    rest: list[Any] = []
    for e in plain:
        loc = tuple(e["loc"])
        if e["type"] == "missing" and loc and isinstance(loc[-1], int):
            short[loc[:-1]] = max(short.get(loc[:-1], 0), loc[-1] + 1)
        else:
            rest.append(e)
    lines = [f"{source}: invalid scenario"]
    for loc, n in short.items():
        value = next(e["input"] for e in plain if tuple(e["loc"][:-1]) == loc)
        got = len(value) if isinstance(value, list | tuple) else "?"
        lines.append(f"  {_path(loc)} = {value!r}: expected {n} values, got {got}")
    for e in rest:
        loc = tuple(e["loc"])
        if not loc:  # a check across keys: its message names them
            lines.append(f"  {_expected(e)}")
            continue
        path = _path(loc)
        if e["type"] == "missing":
            info = _field(loc)
            what = f" ({info.description})" if info is not None and info.description else ""
            lines.append(f"  {path} is missing: expected a value{what}")
            continue
        if e["type"] == "extra_forbidden":
            info = _field(loc[:-1]) if len(loc) > 1 else None
            model = Scenario if len(loc) == 1 else _model_of(info)
            known = sorted(model.model_fields) if model is not None else []
            lines.append(f"  {path} is not a known key" +
                         (f": expected one of {known}" if known else ""))
            continue
        value = e.get("input")
        shown = repr(value) if not isinstance(value, dict) else "{...}"
        lines.append(f"  {path} = {shown}: {_expected(e)}")
    return "\n".join(lines)


def _model_of(info: Any) -> Any:
    if info is None:
        return None
    ann = info.annotation
    return next((a for a in getattr(ann, "__args__", (ann,))
                 if isinstance(a, type) and issubclass(a, BaseModel)), None)


def _value_at(errors: Sequence[Any], base: tuple[Any, ...]) -> Any:
    for e in errors:
        if tuple(e["loc"]) == (*base, e["loc"][len(base)]) and "[" in str(e["loc"][len(base)]):
            return e.get("input")
    return None


def _path(loc: tuple[Any, ...]) -> str:
    return ".".join(str(p) for p in loc) or "(top level)"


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
        raise ScenarioError(f"scenario {name!r} is unknown{did_you_mean(name, builtin_names())}"
                            f": expected a file or one of {builtin_names()}")
    return f.read_text(encoding="utf-8")


def _read(name_or_path: str | Path) -> tuple[dict[str, Any], str]:
    """Built-in names first; then a path to a file, or any name ending in ``.toml``."""
    p = Path(name_or_path)
    if isinstance(name_or_path, str) and name_or_path in builtin_names():
        text, source = builtin_text(name_or_path), f"<builtin {name_or_path}>"
    elif p.suffix == ".toml" or p.is_file():
        if not p.is_file():
            raise ScenarioError(f"{p}: no such scenario file")
        try:
            text, source = p.read_text(encoding="utf-8"), str(p)
        except (OSError, UnicodeDecodeError) as exc:
            raise ScenarioError(f"{p}: cannot read the scenario file: {exc}") from None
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
        keys = {o.split("=", 1)[0].strip() for o in overrides}
        if "description" not in keys and isinstance(data.get("description"), str):
            # the description speaks of the file's values: say what was changed
            data["description"] = (f"{data['description']} (overridden: "
                                   f"{', '.join(o.strip() for o in overrides)})")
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
