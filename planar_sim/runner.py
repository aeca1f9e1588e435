"""The closed loop: a scenario's Simulator and Controller, run to a :class:`RunResult`.

A run returns data (arrays, metrics, ``to_pandas()``); drawing lives in
:mod:`planar_sim.plots`. The log holds one row per control step: the true state, the
reference, the measurement, the command and everything the controller reports (its
diagnostics: desired wrench, allocation, bounds, desired and measured slips, ...).

The loop logs what only exists during the run (state, measurement, command, the
controller's values). The reference columns (the reference point at each time and
the foot point of the true position on the path) depend only on the logged time and
position, so they are filled after the loop, in one compiled pass for a
``PathReference`` (``sample_many``, ``project_many``): the same values, in the same
order of projection, as calling ``sample`` and ``project`` at each step.

Reliability:

* a diverging plant (:class:`~planar_sim.errors.SimulationError`) or a Ctrl-C stops
  the loop; the result keeps every row run so far and is flagged ``partial``;
* :meth:`RunResult.save` writes each file to a temporary name, then renames it, so an
  interrupted save never leaves a corrupt file.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
from functools import lru_cache, partial
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import qprover.allocation as allocation
import qprover.control as control
import qprover.trajectory as trajectory
from qprover.compiled import entry_point
from qprover.control.base import Controller, as_logged
from qprover.errors import ParameterError, QproverError
from qprover.metrics import RunMetrics, StabilityCriterion, compute_metrics
from qprover.registry import did_you_mean
from qprover.terramechanics import Soil, get_preset
from qprover.trajectory.base import Reference
from qprover.validation import four
from qprover.vehicle import VehicleParams

from .compiled_loop import CompiledLoop, Phase, compiled_loop
from .compiled_loop import log_io as log_io_kernel
from .errors import SimulationError
from .scenario import Scenario, ScenarioError, SoilSpec, StackOptionError, scenario_to_toml
from .sensors import Noise, SensorModel
from .simulator import Simulator
from .terrain import Polygon, Rectangle, SoilPatch, Terrain

__all__ = [
    "ClosedLoop",
    "RunResult",
    "build_closed_loop",
    "check_option_names",
    "check_stack_options",
    "run_scenario",
    "unused_tables",
    "write_atomic",
    "write_text_atomic",
]

_W = (1, 2, 3, 4)


# ---------------------------------------------------------------------------------------
# Building the parts of a scenario
# ---------------------------------------------------------------------------------------


_FIELD_MSG = re.compile(r"^[A-Za-z_][\w.]*\.(\w+) = (.*)$", re.S)


def _at(path: str, fn: Callable[[], Any], where: dict[str, str] | None = None) -> Any:
    """Run a constructor; re-raise its ParameterError as a ScenarioError at ``path``.

    A library message ``Owner.field = value ...`` becomes ``path.field = value ...``, so
    the error names the scenario's key path (``controller.gains.k_f = -1.0 ...``);
    ``where`` maps a field to its own table when it is not ``path`` (``weights`` ->
    ``controller.allocator``).
    """
    try:
        return fn()
    except ParameterError as exc:
        m = _FIELD_MSG.match(str(exc))
        if m:
            table = (where or {}).get(m.group(1), path)
            msg = f"{table}.{m.group(1)} = {m.group(2)}"
        else:
            msg = f"{path}: {exc}"
        raise ScenarioError(msg) from None


def build_soil(spec: SoilSpec, path: str) -> Soil:
    """The soil of a ``SoilSpec``: a preset plus field overrides (:meth:`Soil.override`:
    unless given, ``mu_ls`` follows ``tan(phi)`` and ``d_ls`` follows ``K``)."""
    base = get_preset(spec.preset)
    over = spec.overrides()
    return _at(path, lambda: base.override(**over) if over else base)


def build_vehicle(sc: Scenario) -> VehicleParams:
    """The scenario's rover."""
    return _at("vehicle", lambda: VehicleParams.paper(**sc.vehicle.overrides()))


def build_terrain(sc: Scenario) -> Soil | Terrain:
    """The true terrain: a uniform soil, or a default soil with patches."""
    default = build_soil(sc.terrain.soil, "terrain.soil")
    if not sc.terrain.patches:
        return default
    patches = []
    for i, p in enumerate(sc.terrain.patches):
        soil = build_soil(p.soil, f"terrain.patches.{i}.soil")
        shape: Any
        if p.rectangle is not None:
            shape = _at(f"terrain.patches.{i}.rectangle", partial(Rectangle, *p.rectangle))
        else:
            shape = _at(f"terrain.patches.{i}.polygon", partial(Polygon, tuple(p.polygon or ())))
        patches.append(SoilPatch(shape=shape, soil=soil))
    return _at("terrain", lambda: Terrain(default=default, patches=tuple(patches)))


def build_reference(sc: Scenario) -> Reference:
    """A fresh reference of the scenario (each user gets its own projector state)."""
    return _at("reference", lambda: trajectory.get(sc.reference.path, **sc.reference.params()))


def build_sensors(sc: Scenario) -> SensorModel:
    """The sensor noise model."""
    s = sc.sensors
    return _at("sensors", lambda: SensorModel(**{
        name: Noise(sigma=n.sigma, bias=n.bias, quantum=n.quantum)
        for name, n in (("encoders", s.encoders), ("ground_velocity", s.ground_velocity),
                        ("yaw_rate", s.yaw_rate), ("position", s.position),
                        ("heading", s.heading))
    }))


@lru_cache(maxsize=32)
def _loopshaped_schedule(
    vehicle: VehicleParams, soil: Soil, crossover: float, pm_deg: float, ms: float,
    rate_hz: float, discretisation: str,
) -> Any:
    import qprover.slip_loop as slip_loop
    from qprover.slip_loop.study import DEFAULT_S0, DEFAULT_V0

    res = slip_loop.loopshape(
        vehicle, soil,
        slip_loop.LoopTargets(crossover=crossover, min_phase_margin_deg=pm_deg,
                              max_sensitivity=ms),
        DEFAULT_V0, DEFAULT_S0,
        sampling=slip_loop.SampleHold(1.0 / rate_hz, discretisation=discretisation),  # type: ignore[arg-type]
        schedule=True,
    )
    return res.schedule


def slip_gains_for(sc: Scenario, vehicle: VehicleParams, soil: Soil) -> dict[str, Any]:
    """The slip-PI options of the stack: fixed gains, or the loop-shaped design.

    ``slip_gains = "loopshaped"`` runs :func:`qprover.slip_loop.loopshape` on the
    controller's soil estimate over the study envelope (v0 0.1-3 m/s, s0 -0.9..0.9), at
    the control rate with the stack's PI discretisation, and schedules the gains on the
    measured forward speed. The design is cached per (vehicle, soil, targets, rate).
    """
    g = sc.controller.slip_gains
    if g == "loopshaped":
        ls = sc.controller.loopshaped
        disc = str(sc.controller.options.get("slip_discretisation", "implicit"))
        sched = _at("controller.loopshaped", lambda: _loopshaped_schedule(
            vehicle, soil, ls.crossover_rad_s, ls.min_phase_margin_deg, ls.max_sensitivity,
            sc.controller.rate_hz, disc))
        kp, ki = sched.gains_at(0.0)
        return {"slip_kp": kp, "slip_ki": ki, "slip_schedule": sched}
    return {"slip_kp": g.kp, "slip_ki": g.ki}


def _and(names: list[str]) -> str:
    """``a``, ``a and b``, ``a, b and c``."""
    return names[0] if len(names) == 1 else f"{', '.join(names[:-1])} and {names[-1]}"


def _declared_parts() -> tuple[dict[str, frozenset[str]], dict[str, frozenset[str]]]:
    """The options of the stack families and of the allocators that say what they take
    (one added from outside may not: its own constructor then refuses what it does not
    take, when it is built)."""
    families = {f: n for f, n in control.family_options().items() if n is not None}
    allocators = {a: n for a in allocation.available()
                  if (n := allocation.options_of(a)) is not None}
    return families, allocators


def _option_tables(sc: Scenario, families: Sequence[str]) -> list[tuple[str, dict[str, Any], str]]:
    """``(key path, table, kind)`` of the scenario's option tables: ``[controller.options]``
    (kind ``"stacks"``), ``[controller.allocator]`` and the tables inside
    ``[controller.options]`` that hold allocator options for a stack of one of
    ``families`` (its class's ``ALLOCATOR_OPTION_TABLES``; kind ``"allocators"``)."""
    c = sc.controller
    tables = [("controller.options", c.options, "stacks"),
              ("controller.allocator", c.allocator, "allocators")]
    nested = {name for f in families
              for name in getattr(control.REGISTRY[f].stack_class, "ALLOCATOR_OPTION_TABLES", ())}
    tables += [(f"controller.options.{name}", c.options[name], "allocators")
               for name in sorted(nested) if isinstance(c.options.get(name), dict)]
    return tables


def _misspelt(table: str, key: str, kind: str, parts: dict[str, frozenset[str]],
              can: str) -> ScenarioError:
    """The error for a key that none of the ``parts`` takes: its path, the closest
    option of any of them, and ``can`` (what the part at hand takes)."""
    hint = did_you_mean(key, set().union(*parts.values()))
    return ScenarioError(f"{table}.{key} is not an option of any of the {kind}{hint}: {can}")


def check_option_names(sc: Scenario) -> None:
    """Refuse a key of the scenario's option tables that no stack (or no allocator)
    takes: a misspelt option most likely. ``qprover compare`` checks this before it
    asks which stacks take the scenario's options (:func:`check_stack_options`).

    The message names the key path, the closest option of any stack (or allocator), and
    every option the stacks (or the allocators) take. A table whose parts do not all
    say what they take (one added from outside) is left to their constructors.

    Raises
    ------
    ScenarioError
        For a key that no stack (or no allocator) takes.
    """
    families, allocators = _declared_parts()
    everyone = {"stacks": (families, len(families) == len(control.REGISTRY)),
                "allocators": (allocators, len(allocators) == len(allocation.available()))}
    for table, given, kind in _option_tables(sc, list(families)):
        parts, complete = everyone[kind]
        if not complete:
            continue
        known = set().union(*parts.values())
        for key in given:
            if key not in known:
                raise _misspelt(table, key, kind, parts,
                                f"the {kind} take some of {sorted(known)}")


def check_stack_options(sc: Scenario, stack: str) -> None:
    """Check the keys of the scenario's ``[controller.options]`` and
    ``[controller.allocator]`` against the options the stack and its allocator take
    (:func:`qprover.control.options_of`, :func:`qprover.allocation.options_of`), before
    anything is built.

    The tables inside ``[controller.options]`` that hold allocator options (the stack
    class's ``ALLOCATOR_OPTION_TABLES``, such as ``low_speed_allocator_options``) are
    checked as ``[controller.allocator]`` is. The baseline has no allocator and leaves
    ``[controller.allocator]`` alone, but a key there that no allocator takes is an error
    for it too.

    Raises
    ------
    StackOptionError
        For a key that another stack family or allocator takes but this stack does not
        (``qprover compare`` leaves such a stack out).
    ScenarioError
        For a key that no stack (or no allocator) takes: a misspelt option most likely.
        The message names the key path, the closest option, and the options this stack
        takes.
    """
    family, _, allocator = stack.partition("/")
    families, allocators = _declared_parts()
    own = allocation.options_of(allocator) if allocator else frozenset()
    takes_of = {"controller.options": control.options_of(stack)}
    for table, given, kind in _option_tables(sc, [family]):
        takes = takes_of.get(table, own)
        if takes is None:  # a part that does not say
            continue
        parts = families if kind == "stacks" else allocators
        who = f"stack {stack!r}" if table == "controller.options" else f"allocator {allocator!r}"
        for key in given:
            if key in takes:
                continue
            takers = [name for name, names in parts.items() if key in names]
            if not takers:
                raise _misspelt(table, key, kind, parts,
                                f"{who} takes some of {sorted(takes)}" if takes else
                                f"{who} takes no options" if allocator or kind == "stacks" else
                                f"stack {stack!r} has no allocator")
            if allocator or kind == "stacks":  # the baseline leaves allocator options alone
                raise StackOptionError(
                    f"{table}.{key}: stack {stack!r} does not take this option (an option "
                    f"of the {_and(takers)} {kind})", stack, (key,))


def _uses_estimator(stack: str) -> bool:
    """Whether the stack ``stack`` takes the scenario's ``[controller.estimator]``: its
    family's options name ``estimator_options`` (the adaptive stacks')."""
    return "estimator_options" in (control.options_of(stack) or ())


def unused_tables(sc: Scenario, stack: str) -> list[str]:
    """The scenario's tables that the stack ``stack`` does not use, for a note: the
    ``[controller.allocator]`` of a stack without an allocator (the baseline), the
    ``[controller.estimator]`` of a stack without an estimator. A scenario may set them
    for the other stacks it runs (``qprover compare``), so they are not errors."""
    c = sc.controller
    out = []
    if c.allocator and not stack.partition("/")[2]:
        out.append("[controller.allocator]")
    if c.estimator and not _uses_estimator(stack):
        out.append("[controller.estimator]")
    return out


def build_controller(
    sc: Scenario, stack: str, vehicle: VehicleParams, estimate: Soil, reference: Reference
) -> Controller:
    """The controller stack ``stack`` with the scenario's options (checked first by
    :func:`check_stack_options`)."""
    check_stack_options(sc, stack)
    c = sc.controller
    known = [f.name for f in fields(control.TrackingGains)]
    for key in c.gains:
        if key not in known:
            raise ScenarioError(f"controller.gains.{key} is not a gain: expected one of {known}")
    gains = _at("controller.gains", lambda: control.TrackingGains(**c.gains))
    opts: dict[str, Any] = dict(gains=gains, rate_hz=c.rate_hz, **c.options)
    if stack != "baseline":
        opts.update(s_max=c.s_max, allocator_options=dict(c.allocator))
        opts.update(slip_gains_for(sc, vehicle, estimate))
    if _uses_estimator(stack):
        opts["estimator_options"] = dict(c.estimator)
    where = {**{k: "controller.allocator" for k in c.allocator},
             **{k: "controller.estimator" for k in c.estimator},
             **{k: "controller.options" for k in c.options}}

    def build() -> Controller:
        return control.get(stack, vehicle, estimate, reference, **opts)

    try:
        return _at("controller", build, where)
    except QproverError as exc:
        if isinstance(exc, ScenarioError) or "backend" not in c.allocator:
            raise
        raise ScenarioError(f"controller.allocator.backend = {c.allocator['backend']!r}: "
                            f"{exc}") from None


# ---------------------------------------------------------------------------------------
# The result
# ---------------------------------------------------------------------------------------


def write_atomic(path: Path, write: Callable[[Path], object]) -> Path:
    """Write a file through a temporary sibling and an atomic rename.

    The file gets the mode of any new file, ``0o666 & ~umask`` (0644 under umask 022),
    not the 0600 of the temporary.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def write_text_atomic(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` as UTF-8 (what TOML requires, and JSON's default),
    whatever the locale, through :func:`write_atomic`."""
    return write_atomic(path, lambda p: p.write_text(text, encoding="utf-8"))


def _umask() -> int:
    """The process's umask (read by setting it and putting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@dataclass
class RunResult:
    """One closed-loop run: the scenario, the stack, the log and the metrics.

    Attributes
    ----------
    scenario : Scenario
        The resolved scenario.
    stack : str
        The controller stack's name.
    columns : list of str
        Names of the log's columns (see ``docs/user-guide.md``).
    data : ndarray (N, len(columns))
        The log, one row per control step.
    metrics : RunMetrics
        The run's metrics (``docs/metrics.md``).
    error : str or None
        Why the run stopped early (divergence, interruption), else None.
    """

    scenario: Scenario
    stack: str
    columns: list[str]
    data: NDArray[np.float64]
    metrics: RunMetrics
    error: str | None = None
    compile_time_s: float = 0.0
    #: ``soil_estimate`` and ``soil_estimate_error`` of an adaptive stack (else None).
    estimation: dict[str, Any] | None = None
    _index: dict[str, int] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self._index = {c: i for i, c in enumerate(self.columns)}

    @property
    def partial(self) -> bool:
        """True when the run stopped before the scenario's duration."""
        return self.metrics.partial

    @property
    def interrupted(self) -> bool:
        """True when Ctrl-C stopped the run."""
        return self.error is not None and self.error.startswith("interrupted")

    @property
    def status(self) -> str:
        """``"stable"``, ``"unstable"`` (ran to the end, failed the criterion),
        ``"diverged"`` (the plant left its sanity bounds) or ``"interrupted"``."""
        if self.interrupted:
            return "interrupted"
        if self.error is not None:
            return "diverged"
        return "stable" if self.metrics.stable else "unstable"

    def __getitem__(self, name: str) -> NDArray[np.float64]:
        """One column of the log."""
        try:
            return self.data[:, self._index[name]]
        except KeyError:
            raise KeyError(f"no log column {name!r}; columns: {self.columns}") from None

    def wheels(self, prefix: str) -> NDArray[np.float64]:
        """The (N, 4) block ``prefix_1 .. prefix_4``."""
        return np.column_stack([self[f"{prefix}_{i}"] for i in _W])

    def to_pandas(self) -> Any:
        """The log as a pandas DataFrame (one row per control step)."""
        import pandas as pd

        return pd.DataFrame(self.data, columns=self.columns)

    def save(self, out: Path, *, csv: bool = False) -> list[Path]:
        """Write ``metrics.json``, ``log.parquet`` (or ``log.csv``) and ``scenario.toml``."""
        out = Path(out)
        meta = {"stack": self.stack, "scenario": self.scenario.name, "status": self.status,
                "error": self.error, **self.metrics.to_dict(),
                **(self.estimation or {}), "compile_time_s": self.compile_time_s}
        written = [
            write_text_atomic(out / "metrics.json", json.dumps(meta, indent=2) + "\n"),
            write_text_atomic(out / "scenario.toml", scenario_to_toml(self.scenario)),
        ]
        df = self.to_pandas()
        if csv:
            written.append(write_atomic(out / "log.csv", lambda p: df.to_csv(p, index=False)))
        else:
            written.append(write_atomic(
                out / "log.parquet",
                lambda p: df.to_parquet(p, index=False, engine="pyarrow")))
        return written


# ---------------------------------------------------------------------------------------
# The loop
# ---------------------------------------------------------------------------------------

_DIAG_SKIP = {"t", "alloc_status"}


@dataclass
class ClosedLoop:
    """The parts of one run, built from a scenario (see :func:`build_closed_loop`)."""

    scenario: Scenario
    stack: str
    vehicle: VehicleParams
    simulator: Simulator
    controller: Controller
    reference: Reference  # the runner's own copy, for the log and the metrics
    steps_per_control: int
    criterion: StabilityCriterion = field(default_factory=StabilityCriterion)
    #: Run the periods in the compiled loop where it applies (``planar_sim.
    #: compiled_loop``: the same log to the last bit); False: every period in Python.
    compiled_loop: bool = True

    def needs_warm_up(self) -> bool:
        """True until a loop of this kind has run in this process (kernels not loaded)."""
        return _warm_key(self) not in _WARMED

    def warm_up(self) -> float:
        """Compile the loop's kernels (or load them from numba's cache) outside any timing.

        Runs a throwaway copy of this loop for a few control steps, once per kind of
        loop (stack, path, patches) in a process; returns the seconds it took (0.0
        when already done). The run itself is untouched: the copy has its own plant,
        controller and reference.
        """
        key = _warm_key(self)
        if key in _WARMED:
            return 0.0
        t0 = time.perf_counter()
        sc = self.scenario
        short = sc.model_copy(update={"duration_s": _WARM_STEPS / sc.controller.rate_hz})
        try:
            _build_closed_loop(short, self.stack)._run(None, 0.0)
        except SimulationError:
            pass  # a copy that diverges at once still compiled what it ran
        _WARMED.add(key)
        return time.perf_counter() - t0

    def run(
        self,
        progress: Callable[[float, float], None] | None = None,
        *,
        warm_up: bool = True,
    ) -> RunResult:
        """Run the loop for the scenario's duration; see the module docstring.

        With ``warm_up`` (the default) the kernels are compiled first by
        :meth:`warm_up`, so ``wall_time_s`` and ``realtime_factor`` time the simulation
        alone; the compile time is the result's ``compile_time_s``.
        """
        compile_s = self.warm_up() if warm_up else 0.0
        return self._run(progress, compile_s)

    def _run(
        self,
        progress: Callable[[float, float], None] | None,
        compile_s: float,
    ) -> RunResult:
        sc = self.scenario
        sim, ctrl, ref = self.simulator, self.controller, self.reference
        init = sc.initial
        start = ref.sample(0.0)
        sim.reset(x=start.x if init.x is None else init.x,
                  y=start.y if init.y is None else init.y,
                  psi=start.psi if init.psi is None else init.psi,
                  vx=init.vx, vy=init.vy, yaw_rate=init.yaw_rate,
                  wheel_speeds=init.wheel_speeds)
        ctrl.reset()
        ref.reset()
        rate = sc.controller.rate_hz
        n_ctrl = round(sc.duration_s * rate)
        Tc = 1.0 / rate
        nsub = self.steps_per_control

        columns: list[str] | None = None
        buf: NDArray[np.float64] | None = None
        error: str | None = None
        k = 0
        written = 0  # rows of the log filled so far
        # One logging path: the plant and the stack write their fields straight into the
        # log's row (a stack with only diagnostics is adapted by as_logged).
        ctrl = as_logged(ctrl, tuple(_DIAG_SKIP))
        nsim = len(Simulator.LOG_FIELDS)
        report_every = max(1, n_ctrl // 200)
        # The time and the reference columns (ref_*, the foot point of the true position)
        # are filled after the loop (_reference_columns); the loop fills the rest.
        first = 1 + _N_REF_COLUMNS
        z4 = np.zeros(4)
        log_io = entry_point(log_io_kernel, z4, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, z4, z4, 0)
        tau_what = f"{self.stack} torques"
        # The compiled loop (planar_sim.compiled_loop), made after the first period (which
        # sizes the log and makes the stack's fused period); None: every period here.
        fast: CompiledLoop | None = None
        phase = Phase.PYTHON
        resume_at = backoff = 0  # periods kept in Python after calls that stop at once
        wall0 = time.perf_counter()
        try:
            while k < n_ctrl:
                if fast is not None and k >= resume_at:
                    assert buf is not None
                    # up to the next period that reports progress (included), as below
                    end = (n_ctrl if progress is None
                           else min(n_ctrl, -(-k // report_every) * report_every + 1))
                    k0 = k
                    k, phase = fast.run(k, min(end, k + _CHUNK), buf)
                    written = k + 1 if phase is Phase.PLANT else k
                    if phase is Phase.FRONT and k - k0 < _SHORT_CALL:
                        # the periods keep leaving the loop (OSQP at every period, say):
                        # run them here for a while, twice as long each time in a row
                        backoff = min(2 * backoff or _SHORT_CALL, _CHUNK)
                        resume_at = k + 1 + backoff
                    elif phase is not Phase.PYTHON:
                        backoff = 0
                    if phase is Phase.DONE:
                        if progress is not None and (k - 1) % report_every == 0:
                            progress((k - 1) * Tc, sc.duration_s)
                        continue
                t = k * Tc
                steps = nsub
                if phase is Phase.PLANT:  # logged; its next physics step diverges
                    steps -= fast.steps_done  # type: ignore[union-attr]
                    tau_t = tuple(fast.torques.tolist())  # type: ignore[union-attr]
                else:
                    m = sim.measure()
                    if phase is Phase.FRONT:
                        tau = ctrl.finish_period(t, m, fast.code)  # type: ignore[attr-defined,union-attr]
                    elif phase is Phase.TAIL:
                        tau = ctrl.finish_tail(t, m, fast.code)  # type: ignore[attr-defined,union-attr]
                    elif phase is Phase.TORQUES:
                        tau = fast.torques.copy()  # type: ignore[union-attr]
                    else:
                        tau = ctrl.step(t, m)
                    if columns is None:
                        columns = _columns(ctrl.LOG_FIELDS)
                        buf = np.full((n_ctrl, len(columns)), np.nan)
                    assert buf is not None
                    r = buf[k]
                    # four: C-contiguous float64 (4,) arrays, as the kernel's entry takes
                    # them (it raises a named error for anything that is not four numbers)
                    ws = four(m.wheel_speeds, "measurement.wheel_speeds")
                    tau_a = four(tau, tau_what)
                    log_io(r, first, m.x, m.y, m.psi, m.vx, m.vy, m.yaw_rate, ws, tau_a,
                           first + 6 + nsim)
                    sim.log_into(r, first + 6)
                    ctrl.log_into(r, first + 14 + nsim)
                    written = k + 1
                    tau_t = tuple(tau_a.tolist())  # four floats: the plant's validation fast path
                for _ in range(steps):
                    sim.step(tau_t)
                if progress is not None and k % report_every == 0:
                    progress(t, sc.duration_s)
                k += 1
                phase = Phase.PYTHON
                if fast is None and k == 1 and self.compiled_loop:
                    fast = compiled_loop(sim, ctrl, nsub, Tc, first, nsim)
            k = n_ctrl
        except SimulationError as exc:
            error = f"simulation diverged at t = {sim.t:.4f} s: {exc}"
        except KeyboardInterrupt:
            error = f"interrupted at t = {k * Tc:.4f} s"
        if buf is not None and written:
            buf[:written, 0] = np.arange(written) * Tc  # t = k Tc, as in the loop
            _reference_columns(ref, buf[:written], columns or [], Tc)
        wall = time.perf_counter() - wall0
        if progress is not None:
            progress(min(k * Tc, sc.duration_s), sc.duration_s)
        if columns is None or buf is None or written < 2:
            raise SimulationError(f"the run stopped after {written} control steps: {error}",
                                  last_state=sim.state)
        data = buf[:written]
        # Derived columns, vectorised after the loop: rim speeds R omega [m/s].
        omega = data[:, [columns.index(f"omega_{i}") for i in _W]]
        data = np.hstack([data, self.vehicle.radius * omega])
        columns = [*columns, *(f"rim_speed_{i}" for i in _W)]
        res = _result(self, columns, data, wall, error)
        res.compile_time_s = compile_s
        est = getattr(self.controller, "estimator", None)
        if est is not None:  # an adaptive stack: its estimate against the soil under it
            from qprover.estimation import estimate_metrics

            end = data[-1]
            under = self.simulator.terrain.soil_at(float(end[columns.index("x")]),
                                                   float(end[columns.index("y")]))
            res.estimation = estimate_metrics(est, under, self.vehicle)
        return res


#: Periods of one call of the compiled loop at the most (a Ctrl-C waits for the call).
_CHUNK = 4096
#: A call of the compiled loop that stops at Phase.FRONT within this many periods is
#: short: the next periods run in Python (16, 32, ... up to _CHUNK periods in a row).
_SHORT_CALL = 16
#: Control steps of the throwaway loop of :meth:`ClosedLoop.warm_up`.
_WARM_STEPS = 20
#: Kinds of loop already warmed up in this process (see :func:`_warm_key`).
_WARMED: set[tuple[Any, ...]] = set()


def _warm_key(loop: ClosedLoop) -> tuple[Any, ...]:
    sc = loop.scenario
    return (loop.stack, sc.reference.path, bool(sc.terrain.patches),
            sc.controller.slip_gains == "loopshaped")


#: The reference columns, first in every log and filled after the loop.
_REF_COLUMNS = ("ref_x", "ref_y", "ref_psi", "ref_v", "ref_curvature", "ref_s",
                "cross_track", "path_psi", "path_s", "heading_error", "path_speed")
_N_REF_COLUMNS = len(_REF_COLUMNS)


def _reference_columns(
    ref: Reference, data: NDArray[np.float64], columns: list[str], Tc: float
) -> None:
    """Fill the reference columns of the log rows ``data`` in place.

    The reference point at each row's time and the foot point of the true position
    (``x``, ``y``), projected in order from the start of the path as the loop would,
    in one compiled pass when the reference has one (``PathReference.sample_many`` and
    ``project_many``), else call by call. ``heading_error = psi - path_psi`` and
    ``path_speed`` is the foot point's arc rate (0 on the first row).
    """
    t = data[:, columns.index("t")]
    x = data[:, columns.index("x")]
    y = data[:, columns.index("y")]
    psi = data[:, columns.index("psi")]
    many = getattr(ref, "sample_many", None), getattr(ref, "project_many", None)
    if callable(many[0]) and callable(many[1]):
        rp = many[0](t)
        pr = many[1](x, y)
    else:
        rp = np.array([ref.sample(float(ti)) for ti in t])
        pr = np.array([ref.project(float(xi), float(yi)) for xi, yi in zip(x, y, strict=True)])
    n = data.shape[0]
    block = np.empty((n, _N_REF_COLUMNS))
    block[:, 0:6] = rp[:, 0:6]  # x, y, psi, v, curvature, s_arc
    block[:, 6] = pr[:, 1]  # d
    block[:, 7] = pr[:, 4]  # psi at the foot
    block[:, 8] = pr[:, 0]  # s_arc of the foot
    block[:, 9] = psi - pr[:, 4]
    block[:, 10] = 0.0
    if n > 1:
        block[1:, 10] = np.diff(pr[:, 0]) / Tc
    data[:, 1:1 + _N_REF_COLUMNS] = block


def _columns(fields: Sequence[str]) -> list[str]:
    """The log's columns: time, reference, measurement, plant, torques, then the stack's
    ``fields`` (prefixed ``ctrl_``)."""
    cols = ["t", *_REF_COLUMNS]
    cols += ["meas_x", "meas_y", "meas_psi", "meas_vx", "meas_vy", "meas_yaw_rate"]
    cols += list(Simulator.LOG_FIELDS)
    cols += [f"meas_omega_{i}" for i in _W]
    cols += [f"torque_{i}" for i in _W]
    return cols + [f"ctrl_{f}" for f in fields]


def _result(
    loop: ClosedLoop, columns: list[str], data: NDArray[np.float64], wall: float,
    error: str | None,
) -> RunResult:
    idx = {c: i for i, c in enumerate(columns)}

    def col(name: str) -> NDArray[np.float64]:
        return data[:, idx[name]]

    def block(prefix: str) -> NDArray[np.float64]:
        return np.column_stack([col(f"{prefix}_{i}") for i in _W])

    ref_final = loop.reference.sample(float(col("t")[-1]))

    def opt(name: str, default: float) -> NDArray[np.float64]:
        return col(name) if name in idx else np.full(data.shape[0], default)

    metrics = compute_metrics(
        t=col("t"),
        x=col("x"),
        y=col("y"),
        cross_track=col("cross_track"),
        heading_error=col("heading_error"),
        path_speed=col("path_speed"),
        ref_speed=col("ref_v"),
        ref_x_final=ref_final.x,
        ref_y_final=ref_final.y,
        slips=block("slip"),
        rim_speeds=block("rim_speed"),
        vx=col("vx"),
        torques=block("torque"),
        wheel_speeds=block("omega"),
        allocation_time_s=opt("ctrl_alloc_time_s", math.nan),
        fallback=opt("ctrl_fallback", 0.0) > 0.5,
        saturated=opt("ctrl_saturated", 0.0) > 0.5,
        wall_time_s=wall,
        partial=error is not None,
        criterion=loop.criterion,
        # a running count in the log: its last value is the run's
        mpc_fallback_count=int(opt("ctrl_mpc_fallback_count", 0.0)[-1]),
        # the plan drove the wheels: a plan in use (its last solve succeeded) and no guard
        mpc_active=(col("ctrl_mpc_active") * (1.0 - opt("ctrl_mpc_guarded", 0.0))
                    if "ctrl_mpc_active" in idx else None),
    )
    if error is not None and error.startswith("interrupted"):
        # stopped by the user: neither a divergence nor a recovery
        metrics = dataclasses.replace(metrics, diverged_at_s=None, failure="interrupted",
                                      recovered=False)
    return RunResult(scenario=loop.scenario, stack=loop.stack, columns=columns, data=data,
                     metrics=metrics, error=error)


def build_closed_loop(sc: Scenario, stack: str | None = None) -> ClosedLoop:
    """Build the simulator, the controller and the runner's reference of a scenario.

    Raises
    ------
    ScenarioError
        When a value is rejected by the library (the message names the key path).
    """
    try:
        return _build_closed_loop(sc, stack)
    except ScenarioError as exc:
        raise exc.at(sc.source) from None


def _build_closed_loop(sc: Scenario, asked: str | None) -> ClosedLoop:
    stack = asked or sc.controller.stack
    if stack not in control.available():  # the one asked for, or the scenario's own
        what = f"stack {stack!r} is unknown" if asked else f"controller.stack = {stack!r}"
        raise ScenarioError(f"{what}{did_you_mean(stack, control.available())}: expected "
                            f"one of {control.available()}")
    vehicle = build_vehicle(sc)
    terrain = build_terrain(sc)
    true_soil = terrain if isinstance(terrain, Soil) else terrain.default
    estimate = build_soil(sc.estimate, "estimate") if sc.estimate is not None else true_soil
    ratio = 1.0 / (sc.controller.rate_hz * sc.simulation.dt)
    nsub = round(ratio)
    if nsub < 1 or abs(ratio - nsub) > 1e-9 * ratio:
        raise ScenarioError(
            f"controller.rate_hz = {sc.controller.rate_hz:g} and simulation.dt = "
            f"{sc.simulation.dt:g}: the control period must be a whole number of physics steps"
        )
    # the scenario sets these from its own tables: not options
    options = [o for o in Simulator._OPTIONS if o not in ("sensors", "seed", "limits")]
    for key in sc.simulation.options:
        if key not in options:
            raise ScenarioError(f"simulation.options.{key} = {sc.simulation.options[key]!r} is "
                                f"not a Simulator option: expected one of {options}")
    sim = _at("simulation", lambda: Simulator(
        vehicle, terrain, sc.simulation.dt, sensors=build_sensors(sc), seed=sc.seed,
        wheel_model=sc.terrain.model, **sc.simulation.options),
        {k: "simulation.options" for k in sc.simulation.options})
    ctrl = build_controller(sc, stack, vehicle, estimate, build_reference(sc))
    return ClosedLoop(scenario=sc, stack=stack, vehicle=vehicle, simulator=sim,
                      controller=ctrl, reference=build_reference(sc), steps_per_control=nsub)


def run_scenario(
    sc: Scenario,
    stack: str | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> RunResult:
    """Build and run one scenario with one stack (default: the scenario's)."""
    return build_closed_loop(sc, stack).run(progress=progress)
