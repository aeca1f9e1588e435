"""The planar plant: a pymunk rigid body pushed by four terramechanic wheels.

One ``pymunk.Space`` with zero gravity (top view) holds one dynamic body of mass
``m_c + 4 m_r`` and yaw inertia ``VehicleParams.yaw_inertia``. Each wheel i carries two
states of its own, its spin rate omega_i and the lateral displacement d_l,i of its
contact patch; the soil model is :mod:`qprover.terramechanics`.

Each sub-step of length h (``dt / substeps``), for each wheel (``docs/simulator.md``
gives the equations in full):

1. contact-point velocity in the body frame, ``v_x,i = u - r y_i``,
   ``v_y,i = v + r x_i``;
2. slip ``s_i`` (Eq. 1 as corrected in ``docs/theory.md``, the formula of
   :func:`qprover.terramechanics.slip_ratio`);
3. spin ``J d(omega)/dt = Gamma - R F_t(s)``, advanced linearly-implicitly (one
   backward-Euler Newton step with the local slope dF_t/ds ds/domega), which is stable
   for any h however stiff the wheel is at low speed;
4. longitudinal force ``DP = F_t - R_r`` (Eq. 3), the compaction resistance R_r (Eq. 4)
   opposing the wheel-centre velocity through an implicit Coulomb "stick" law that can
   neither create creep at rest nor reverse the velocity within a step;
5. lateral force (Eq. 6 corrected) from d_l, advanced implicitly by the relaxation law
   ``d(d_l)/dt = v_y,i - (V_roll / L) d_l``;

then the four wheel forces are applied to the body (resultant force and moment about G)
and pymunk advances the body by h (Chipmunk's order: the pose with the velocity at the
start of the sub-step, then the velocity with the forces; the forces then reset).

:class:`OneWheelSimulator` is the same wheel law on a single wheel carrying a quarter
of the vehicle in straight-line motion (the paper's Fig. 10 set-up), without pymunk.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import pymunk
from numpy.typing import NDArray

from qprover.validation import check_finite, check_range
from qprover.errors import ParameterError
from qprover.measurement import Measurement
from qprover.terramechanics import (
    SLIP_SPEED_FLOOR,
    ContactModel,
    ContactPatch,
    Soil,
    slip_ratio,
    slip_scalar,
)
from qprover.vehicle import GRAVITY, VehicleParams

from .body import body_handle, chipmunk_lib, memory_layout_verified
from .errors import SimulationError
from .sensors import SensorModel
from .terrain import Terrain
from .wheel_kernel import advance_wheels, plant_log, plant_substep

__all__ = [
    "LOAD_QUANTUM",
    "OneWheelSimulator",
    "OneWheelState",
    "SanityLimits",
    "SimState",
    "Simulator",
]

#: Step [N] to which normal loads are rounded under load transfer, so that the contact
#: patches (sinkage, contact length, F_m ...) come from a cache instead of a root solve.
LOAD_QUANTUM = 0.01

#: Safety factor of the rolling-resistance stick law: in the stuck regime the
#: wheel-centre velocity shrinks by at least this factor per sub-step, never reverses.
_STICK_FACTOR = 0.5

_tuple_new = tuple.__new__  # builds a named tuple without its Python-level __new__

RelaxationLaw = Literal["max", "rim", "ground"]
_RELAXATION_CODES = {"max": 0, "rim": 1, "ground": 2}


# ---------------------------------------------------------------------------------------
# Parameters and snapshots
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SanityLimits:
    """Bounds beyond which the state counts as diverged.

    Parameters
    ----------
    body_speed : float
        Largest ground speed of G [m/s] (default 50).
    rim_speed : float
        Largest rim speed ``|R omega|`` of any wheel [m/s] (default 100).
    yaw_rate : float
        Largest ``|yaw rate|`` [rad/s] (default 100).
    """

    body_speed: float = 50.0
    rim_speed: float = 100.0
    yaw_rate: float = 100.0

    def __post_init__(self) -> None:
        units = {"body_speed": "m/s", "rim_speed": "m/s", "yaw_rate": "rad/s"}
        for name, unit in units.items():
            v = check_range("SanityLimits", name, getattr(self, name), gt=0.0, unit=unit)
            object.__setattr__(self, name, v)


@dataclass(frozen=True, eq=False)
class SimState:
    """An immutable snapshot of the four-wheel plant.

    Wheel arrays are indexed by the wheel numbering of ``docs/theory.md`` (0: rear
    right, 1: front right, 2: front left, 3: rear left) and are read-only.

    Attributes
    ----------
    t : float
        Time [s].
    x, y : float
        Position of the centre of mass G, world frame [m].
    psi : float
        Heading, counter-clockwise from the world x axis [rad] (unwrapped).
    vx, vy : float
        Velocity of G in the body frame (x forward, y left) [m/s].
    yaw_rate : float
        Yaw rate [rad/s], positive counter-clockwise.
    wheel_speeds : ndarray (4,)
        Wheel spin rates omega_i [rad/s].
    slips : ndarray (4,)
        Slip rates s_i [-] at this state (Eq. 1 corrected, ``slip_ratio``).
    d_l : ndarray (4,)
        Lateral displacements of the contact patches [m].
    wheel_forces : ndarray (4, 2)
        Force of the soil on each wheel in the body frame [N]: column 0 the drawbar
        pull ``DP_i = F_t,i - R_r,i`` (rolling resistance included), column 1 the
        lateral force ``F_l,i``. These are the forces applied over the last sub-step
        (zero right after a reset).
    traction : ndarray (4,)
        Raw traction F_t,i [N] applied over the last sub-step (its moment ``R F_t``
        is what brakes the wheel's spin).
    sinkage : ndarray (4,)
        Static sinkage z_i [m] of each wheel under its current load and soil (Eq. 2).
    normal_loads : ndarray (4,)
        Normal loads F_n,i [N] (Eq. 21, or with load transfer).
    """

    t: float
    x: float
    y: float
    psi: float
    vx: float
    vy: float
    yaw_rate: float
    wheel_speeds: NDArray[np.float64]
    slips: NDArray[np.float64]
    d_l: NDArray[np.float64]
    wheel_forces: NDArray[np.float64]
    traction: NDArray[np.float64]
    sinkage: NDArray[np.float64]
    normal_loads: NDArray[np.float64]

    @property
    def speed(self) -> float:
        """Ground speed of G [m/s]."""
        return math.hypot(self.vx, self.vy)

    def __eq__(self, other: object) -> bool:
        """Field-by-field equality, arrays compared element-wise (all equal)."""
        if not isinstance(other, SimState):
            return NotImplemented
        return all(
            np.array_equal(getattr(self, name), getattr(other, name))
            for name in self.__dataclass_fields__
        )

    __hash__ = None  # type: ignore[assignment]  # holds arrays: not hashable


_STATE_FIELDS = tuple(SimState.__dataclass_fields__)


def _new_state(*values: Any) -> SimState:
    """A :class:`SimState` from its field values in order, without the frozen
    dataclass's per-field ``object.__setattr__`` (internal: no validation)."""
    st = object.__new__(SimState)
    st.__dict__.update(zip(_STATE_FIELDS, values, strict=True))
    return st


# ---------------------------------------------------------------------------------------
# The wheel law, shared by both simulators (compiled: planar_sim.wheel_kernel)
# ---------------------------------------------------------------------------------------


class _WheelSet:
    """The wheels' own states (spin, patch displacement) and the wheel-soil law.

    :meth:`advance` evaluates one sub-step of every wheel from the body's velocity and
    writes the results to a scratch array; :meth:`commit` swaps it in once the caller
    has checked them. Used with four wheels by :class:`Simulator` and with one by
    :class:`OneWheelSimulator`, so that both integrate the same law. The arithmetic is
    the compiled :func:`planar_sim.wheel_kernel.advance_wheels`.

    Per wheel i, with the contact-point velocity (v_x, v_y) in the body frame, the rim
    speed ``R omega`` and the sub-step h:

    * Eq. 1 (corrected): ``s = (R omega - v_x) / max(|R omega|, |v_x|, floor)``,
      clipped to [-1, 1] (``qprover.terramechanics.slip_ratio``);
    * Eq. 5: ``F_t(s)`` and its slope ``dF_t/ds`` (evaluated together, one ``expm1``);
    * spin ``J domega/dt = Gamma - R F_t``, linearly implicit:
      ``d_omega = h (Gamma - R F_t) / (J + h R k)``, ``k = dF_t/ds ds/domega >= 0``; the
      traction applied to the body is the same linearised ``F_t + k d_omega``, clipped
      to ``+-F_tmax``;
    * Eqs. 3-4: ``DP = F_t + F_rr``, ``F_rr = -clip(F_t + m_s v_x / h, -R_r, R_r)``
      (rolling resistance as an implicit Coulomb stick law);
    * lateral: ``d_l <- (d_l + h v_y) / (1 + h V_roll / L)``, clipped to
      ``+-cap d_ls``, then Eq. 6 (corrected) ``F_l(d_l)``.

    Attributes
    ----------
    st : ndarray, shape (5, n)
        The current wheel states, rows omega [rad/s], d_l [m], and the traction F_t,
        drawbar pull DP and lateral force F_l [N] applied over the last sub-step.
    consts : ndarray, shape (n, 10)
        Each wheel's :meth:`constants` (set with :meth:`set_constants`).
    """

    __slots__ = ("L_fixed", "cap", "consts", "geo", "prm", "st", "st_n")

    def __init__(
        self,
        px: list[float],
        py: list[float],
        *,
        R: float,
        J: float,
        h: float,
        floor: float,
        m_stick: float,
        relax_law: int,
        L_fixed: float | None,
        cap: float,
        rim_limit: float,
    ) -> None:
        n = len(px)
        self.geo = np.array([px, py], dtype=float)  # wheel positions, body frame [m]
        # h [s], R [m], J [kg m^2], floor [m/s], m_s / h [kg/s], V_roll law (0 max(|R
        # omega|, |v_x|), 1 |R omega|, 2 max(|R omega|, |v|)), rim-speed bound [m/s].
        self.prm = np.array([h, R, J, floor, m_stick / h, float(relax_law), rim_limit])
        self.L_fixed = L_fixed  # relaxation length [m], None: the contact length l
        self.cap = cap  # |d_l| <= cap * d_ls
        self.consts = np.zeros((n, 10))
        self.st = np.zeros((5, n))
        self.st_n = np.zeros((5, n))  # scratch

    @property
    def omega(self) -> NDArray[np.float64]:
        """Spin rates [rad/s] (a view of ``st``)."""
        return self.st[0]

    @property
    def dl(self) -> NDArray[np.float64]:
        """Lateral patch displacements [m]."""
        return self.st[1]

    @property
    def ft(self) -> NDArray[np.float64]:
        """Traction applied over the last sub-step [N]."""
        return self.st[2]

    @property
    def fx(self) -> NDArray[np.float64]:
        """Drawbar pull applied over the last sub-step [N]."""
        return self.st[3]

    @property
    def fy(self) -> NDArray[np.float64]:
        """Lateral force applied over the last sub-step [N]."""
        return self.st[4]

    def reset(self, omega: Sequence[float], dl: Sequence[float]) -> None:
        self.st[:] = 0.0
        self.st_n[:] = 0.0
        self.st[0] = omega
        self.st[1] = dl

    def set_constants(self, i: int, c: tuple[float, ...]) -> None:
        """Give wheel i the constants ``c`` (a :meth:`constants` tuple)."""
        self.consts[i] = c

    def constants(self, p: ContactPatch) -> tuple[float, ...]:
        """The per-(soil, load) constants :meth:`advance` unpacks for one wheel.

        ``(l/K, F_m, F_tmax, R_r, L, d_l max, -mu_ls F_n, d_ls, z, F_n)``, with L the
        relaxation length (the contact length l unless fixed) and ``d_l max = cap d_ls``.
        """
        L = p.l if self.L_fixed is None else self.L_fixed
        return (
            p.l_over_K,
            p.F_m,
            p.F_tmax,
            p.R_r,
            L,
            self.cap * p.d_ls,
            -p.mu_ls * p.Fn,
            p.d_ls,
            p.z,
            p.Fn,
        )

    def advance(
        self, u: float, w: float, r: float, gam: tuple[float, ...]
    ) -> tuple[float, float, float, str]:
        """One sub-step of every wheel; return (F_X, F_Y, M_z, problem).

        ``(u, w)`` is G's velocity in the body frame [m/s], ``r`` the yaw rate [rad/s],
        ``gam`` the motor torques [N m] (a tuple of floats). F_X, F_Y [N] and M_z [N m]
        are the resultant of the wheel forces on the body, in the body frame and about
        G. ``problem`` is empty, or says which wheel's rim speed left the bound (or
        became NaN).
        """
        FX, FY, MZ, bad = advance_wheels(
            self.consts, self.geo, self.prm, u, w, r, gam, self.st, self.st_n
        )
        if bad < 0:
            return FX, FY, MZ, ""
        rim = abs(self.prm[1] * self.st_n[0, bad])
        return FX, FY, MZ, f"wheel {bad + 1} rim speed |R omega| = {rim:.6g} m/s"

    def commit(self) -> None:
        """Swap the last :meth:`advance` results in as the current state."""
        self.st, self.st_n = self.st_n, self.st


# ---------------------------------------------------------------------------------------
# The pymunk body (planar_sim.body)
# ---------------------------------------------------------------------------------------

_LIB_AND_FFI = chipmunk_lib()
#: pymunk's cffi ``lib``, or None to use the public API (tests set it to None).
CHIPMUNK_LIB: Any = _LIB_AND_FFI[0]
#: pymunk's cffi ``ffi`` (for the cpBody memory view).
CHIPMUNK_FFI: Any = _LIB_AND_FFI[1]
#: Whether the cpBody memory layout was verified, so the body is read and driven in its
#: memory (tests set it to False to use the C functions).
CHIPMUNK_MEMORY: bool = memory_layout_verified(CHIPMUNK_LIB, CHIPMUNK_FFI)


# ---------------------------------------------------------------------------------------
# Option checking
# ---------------------------------------------------------------------------------------


def _reject_unknown(owner: str, unknown: dict[str, Any], known: Sequence[str]) -> None:
    if unknown:
        raise ParameterError(
            f"{owner} got unknown keyword(s) {sorted(unknown)}: expected one of {list(known)}"
        )


def _check_int(owner: str, name: str, value: Any, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < lo:
        raise ParameterError(f"{owner}.{name} = {value!r}: expected an integer >= {lo}")
    return int(value)


def _check_relaxation(owner: str, value: Any) -> RelaxationLaw:
    if value not in _RELAXATION_CODES:
        raise ParameterError(
            f"{owner}.lateral_relaxation = {value!r}: expected 'max' (V_roll = "
            "max(|R omega|, |v_x|)), 'rim' (V_roll = |R omega|) or 'ground' (V_roll = "
            "max(|R omega|, hypot(v_x, v_y)))"
        )
    return value  # type: ignore[no-any-return]


def _check_cap(owner: str, value: Any) -> float:
    if isinstance(value, float | int) and value == math.inf:
        return math.inf
    return check_range(owner, "lateral_cap", value, gt=0.0, unit="multiples of d_ls")


def _make_rng(seed: Any) -> tuple[np.random.Generator, Any]:
    if isinstance(seed, np.random.Generator):
        return seed, None
    if seed is None or (isinstance(seed, int | np.integer) and not isinstance(seed, bool)):
        ss = np.random.SeedSequence(None if seed is None else int(seed))
        return np.random.default_rng(ss), ss
    raise ParameterError(
        f"seed = {seed!r}: expected None, an integer or a numpy.random.Generator"
    )


def _check_torques(torques: Any) -> tuple[float, float, float, float]:
    """Return four finite floats or raise ParameterError (shape, NaN, inf, type)."""
    if type(torques) is tuple and len(torques) == 4:
        g1, g2, g3, g4 = torques
        # Fast path: four plain floats (x - x == 0 is False for NaN and inf).
        if (
            type(g1) is float
            and type(g2) is float
            and type(g3) is float
            and type(g4) is float
            and g1 - g1 == 0.0
            and g2 - g2 == 0.0
            and g3 - g3 == 0.0
            and g4 - g4 == 0.0
        ):
            return g1, g2, g3, g4
    if isinstance(torques, np.ndarray):
        if torques.shape != (4,):
            raise ParameterError(
                f"torques has shape {torques.shape}: expected four motor torques, shape (4,) "
                "[N m]"
            )
        items = torques.tolist()
    elif isinstance(torques, list | tuple):
        if len(torques) != 4:
            raise ParameterError(
                f"torques = {torques!r} has {len(torques)} values: expected four motor "
                "torques [N m]"
            )
        items = list(torques)
    else:
        raise ParameterError(
            f"torques = {torques!r}: expected a sequence or array of four motor torques [N m]"
        )
    for g in items:
        if isinstance(g, bool) or not (
            isinstance(g, int | float | np.integer | np.floating)
            or (isinstance(g, np.ndarray) and g.ndim == 0 and g.dtype.kind in "iuf")
        ):
            raise ParameterError(f"torques = {torques!r}: expected four real numbers [N m]")
    g1, g2, g3, g4 = (float(g) for g in items)
    if not (math.isfinite(g1) and math.isfinite(g2) and math.isfinite(g3) and math.isfinite(g4)):
        raise ParameterError(f"torques = {torques!r} contains NaN or inf: expected finite [N m]")
    return g1, g2, g3, g4


def _four(owner: str, name: str, value: Any, unit: str) -> list[float]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(
            f"{owner}.{name} = {value!r}: expected four real numbers [{unit}]"
        ) from None
    if arr.shape != (4,):
        raise ParameterError(
            f"{owner}.{name} = {value!r} has shape {arr.shape}: expected four values [{unit}]"
        )
    out = [float(v) for v in arr.tolist()]
    if not all(math.isfinite(v) for v in out):
        raise ParameterError(f"{owner}.{name} = {value!r} contains NaN or inf: expected finite")
    return out


# ---------------------------------------------------------------------------------------
# The four-wheel simulator
# ---------------------------------------------------------------------------------------


class Simulator:
    """Planar simulator of the four-wheel skid-steering rover on soft soil.

    Parameters
    ----------
    vehicle : VehicleParams
        Mass, inertia and geometry (``VehicleParams.paper()`` for Table I).
    terrain : Soil or Terrain
        A uniform soil, or a :class:`~planar_sim.terrain.Terrain` with patches.
    dt : float
        Physics step [s], ``dt > 0`` (default 1 ms). :meth:`step` advances by dt.
    substeps : int
        Sub-steps per physics step (default 1): each is one wheel update and one
        ``pymunk.Space.step(dt / substeps)``.
    load_transfer : bool
        If True, the normal loads follow the body's accelerations of the previous
        sub-step (quasi-static transfer with a centre-of-gravity height, see
        ``docs/simulator.md``); default False: Eq. 21 on every wheel.
    cg_height : float
        Height of G above the contact plane [m] (default 0.10 m, i.e. G at axle
        height: an assumption, the paper gives none). Used only with load transfer.
    sensors : SensorModel
        Noise of each sensor (default ideal).
    seed : int, numpy.random.Generator or None
        Seed of the sensor noise. With an integer (or None, a fresh entropy seed kept
        for the life of the simulator) every :meth:`reset` restarts the same stream.
    lateral_relaxation : {"max", "rim", "ground"}
        Rolling speed of the relaxation law: ``"max"`` (default) uses
        ``V_roll = max(|R omega|, |v_x|)``, the speed at which the patch meets fresh
        soil; ``"rim"`` uses ``|R omega|`` alone; ``"ground"`` uses
        ``max(|R omega|, hypot(v_x, v_y))``, which also relaxes d_l while the wheel
        slides sideways without rolling (see ``docs/simulator.md``).
    relaxation_length : float or None
        Relaxation length L [m] of the lateral law; None (default) uses each wheel's
        contact length l at its current load and soil.
    lateral_cap : float
        Plastic limit of the patch displacement, ``|d_l| <= lateral_cap * d_ls``
        (default 5: beyond it Eq. 6 is within 0.7 % of saturation and the soil is
        taken to flow); ``math.inf`` disables it.
    slip_floor : float
        Speed floor of the slip denominator [m/s] (default
        :data:`qprover.terramechanics.SLIP_SPEED_FLOOR`).
    limits : SanityLimits
        Divergence bounds (default 50 m/s body speed, 100 m/s rim speed, 100 rad/s).

    Raises
    ------
    ParameterError
        (a ``ValueError``) for an invalid value or an unknown keyword.

    Examples
    --------
    >>> from qprover.terramechanics import Soil
    >>> from qprover.vehicle import VehicleParams
    >>> from planar_sim import Simulator
    >>> sim = Simulator(VehicleParams.paper(), Soil.paper_dry_sand(), dt=1e-3)
    >>> sim.reset(vx=1.0, wheel_speeds=(10.0, 10.0, 10.0, 10.0))
    >>> for _ in range(1000):
    ...     sim.step((1.0, 1.0, 1.0, 1.0))
    >>> round(sim.state.t, 6)
    1.0
    """

    _OPTIONS = (
        "substeps",
        "load_transfer",
        "cg_height",
        "sensors",
        "seed",
        "lateral_relaxation",
        "relaxation_length",
        "lateral_cap",
        "slip_floor",
        "limits",
    )

    def __init__(
        self,
        vehicle: VehicleParams,
        terrain: Soil | Terrain,
        dt: float = 1e-3,
        *,
        substeps: int = 1,
        load_transfer: bool = False,
        cg_height: float = 0.10,
        sensors: SensorModel | None = None,
        seed: int | np.random.Generator | None = None,
        lateral_relaxation: RelaxationLaw = "max",
        relaxation_length: float | None = None,
        lateral_cap: float = 5.0,
        slip_floor: float = SLIP_SPEED_FLOOR,
        limits: SanityLimits | None = None,
        **unknown: Any,
    ) -> None:
        o = "Simulator"
        _reject_unknown(o, unknown, ("vehicle", "terrain", "dt", *self._OPTIONS))
        if not isinstance(vehicle, VehicleParams):
            raise ParameterError(f"{o}.vehicle = {vehicle!r}: expected a VehicleParams")
        self.vehicle = vehicle
        self.terrain = Terrain.coerce(terrain)
        self.dt = check_range(o, "dt", dt, gt=0.0, unit="s")
        self.substeps = _check_int(o, "substeps", substeps, 1)
        if not isinstance(load_transfer, bool):
            raise ParameterError(f"{o}.load_transfer = {load_transfer!r}: expected a bool")
        self.load_transfer = load_transfer
        self.cg_height = check_range(o, "cg_height", cg_height, gt=0.0, unit="m")
        sensors = SensorModel.ideal() if sensors is None else sensors
        if not isinstance(sensors, SensorModel):
            raise ParameterError(f"{o}.sensors = {sensors!r}: expected a SensorModel")
        self.sensors = sensors
        self._ideal_sensors = sensors.is_ideal  # measure() then skips SensorModel.read
        self._rng, self._seed_seq = _make_rng(seed)
        self.lateral_relaxation = _check_relaxation(o, lateral_relaxation)
        self.relaxation_length = (
            None
            if relaxation_length is None
            else check_range(o, "relaxation_length", relaxation_length, gt=0.0, unit="m")
        )
        self.lateral_cap = _check_cap(o, lateral_cap)
        self.slip_floor = check_range(o, "slip_floor", slip_floor, gt=0.0, unit="m/s")
        limits = SanityLimits() if limits is None else limits
        if not isinstance(limits, SanityLimits):
            raise ParameterError(f"{o}.limits = {limits!r}: expected a SanityLimits")
        self.limits = limits
        self._v2_max = limits.body_speed**2  # [m^2/s^2]
        self._r_max = limits.yaw_rate  # [rad/s]

        v = vehicle
        self._h = self.dt / self.substeps  # sub-step [s]
        self._M = v.total_mass  # [kg]
        self._Iz = v.yaw_inertia  # [kg m^2]
        self._R = v.radius  # [m]
        self._J = v.J  # [kg m^2]
        self._tau_max = v.torque_limit  # [N m]
        self._Fn0 = v.normal_load  # Eq. 21 [N]
        pos = v.wheel_positions
        self._px = [float(p) for p in pos[:, 0]]  # wheel x in the body frame [m]
        self._py = [float(p) for p in pos[:, 1]]  # wheel y in the body frame [m]
        # Stick-law mass m_s [kg]: the largest per-wheel mass for which a stuck wheel's
        # velocity cannot overshoot zero in either body mode that moves v_x,i (surge:
        # 4 m_s / M <= 1; yaw: 4 m_s b^2 / I_z <= 1), times a safety factor.
        m_s = _STICK_FACTOR * min(self._M / 4.0, self._Iz / (4.0 * v.b * v.b))
        self._wheels = _WheelSet(
            self._px,
            self._py,
            R=self._R,
            J=self._J,
            h=self._h,
            floor=self.slip_floor,
            m_stick=m_s,
            relax_law=_RELAXATION_CODES[self.lateral_relaxation],
            L_fixed=self.relaxation_length,
            cap=self.lateral_cap,
            rim_limit=limits.rim_speed,
        )
        # Load transfer of each wheel per unit body acceleration [N / (m/s^2)].
        mh = self._M * self.cg_height
        self._load_cx = [-mh * xi / (4.0 * v.a * v.a) for xi in self._px]
        self._load_cy = [-mh * yi / (4.0 * v.b * v.b) for yi in self._py]

        # Wheel-soil constants, cached per soil: the ContactModel, the constants at the
        # static load (Eq. 21) and, under load transfer, per quantised load.
        self._soils = self.terrain.soils  # index 0: the default soil
        self._models = [ContactModel(soil, v.wheel) for soil in self._soils]
        self._static_consts = [
            self._wheels.constants(cm.patch(self._Fn0))  # raises if a soil cannot carry it
            for cm in self._models
        ]
        self._load_consts: list[dict[int, tuple[float, ...]]] = [{} for _ in self._soils]
        if load_transfer:
            for cm in self._models:
                cm.patch(4.0 * self._Fn0)  # the heaviest transferred load must fit too
        self._uniform = self.terrain.is_uniform

        # pymunk: one body, zero gravity (top view).
        self._space = pymunk.Space()
        self._space.gravity = (0.0, 0.0)
        self._body = pymunk.Body(self._M, self._Iz, body_type=pymunk.Body.DYNAMIC)
        self._space.add(self._body)
        self._log_buf = np.zeros(len(self.LOG_FIELDS))  # log_values' block
        # plant_substep's body constants: h [s], M [kg], I_z [kg m^2], bounds.
        self._body_prm = np.array([self._h, self._M, self._Iz, self._v2_max, self._r_max])
        self._cp = body_handle(self._space, self._body, CHIPMUNK_LIB, CHIPMUNK_FFI,
                               CHIPMUNK_MEMORY)

        self.reset()

    # -- set-up -------------------------------------------------------------------------

    def reset(
        self,
        *,
        x: float = 0.0,
        y: float = 0.0,
        psi: float = 0.0,
        vx: float = 0.0,
        vy: float = 0.0,
        yaw_rate: float = 0.0,
        wheel_speeds: Sequence[float] | NDArray[np.float64] = (0.0, 0.0, 0.0, 0.0),
        d_l: Sequence[float] | NDArray[np.float64] = (0.0, 0.0, 0.0, 0.0),
        t: float = 0.0,
        **unknown: Any,
    ) -> None:
        """Put the plant in a given state (default: at rest at the origin, t = 0).

        Parameters
        ----------
        x, y : float
            Position of G, world frame [m].
        psi : float
            Heading [rad].
        vx, vy : float
            Velocity of G in the body frame [m/s].
        yaw_rate : float
            Yaw rate [rad/s].
        wheel_speeds : sequence of 4 floats
            Wheel spin rates [rad/s].
        d_l : sequence of 4 floats
            Lateral patch displacements [m].
        t : float
            Start time [s].

        Raises
        ------
        ParameterError
            For a non-finite value, a wrong shape or an unknown keyword.
        """
        o = "Simulator.reset"
        _reject_unknown(
            o, unknown, ("x", "y", "psi", "vx", "vy", "yaw_rate", "wheel_speeds", "d_l", "t")
        )
        x = check_finite(o, "x", x)
        y = check_finite(o, "y", y)
        psi = check_finite(o, "psi", psi)
        vx = check_finite(o, "vx", vx)
        vy = check_finite(o, "vy", vy)
        yaw_rate = check_finite(o, "yaw_rate", yaw_rate)
        t = check_finite(o, "t", t)
        omegas = _four(o, "wheel_speeds", wheel_speeds, "rad/s")
        dls = _four(o, "d_l", d_l, "m")

        body = self._body
        c, s = math.cos(psi), math.sin(psi)
        body.position = (x, y)
        body.angle = psi
        body.velocity = (c * vx - s * vy, s * vx + c * vy)
        body.angular_velocity = yaw_rate
        body.force = (0.0, 0.0)
        body.torque = 0.0

        self._t0 = t
        self._k = 0  # sub-steps since reset
        self._wheels.reset(omegas, dls)
        self._ax = 0.0  # body-frame acceleration of G over the last sub-step [m/s^2]
        self._ay = 0.0
        self._soil = [self._soils[0]] * 4  # the soil under each wheel
        self._soil_idx = [0] * 4  # its index in self._soils
        self._consts = [self._static_consts[0]] * 4  # each wheel's constants
        for i in range(4):
            self._wheels.set_constants(i, self._consts[i])
        self._read_body()
        if not self._uniform:
            self._update_soils(x, y, psi)
        if self.load_transfer:
            self._update_loads()
        if self._seed_seq is not None:
            self._rng = np.random.default_rng(self._seed_seq)
        self._snapshot: SimState | None = None

    # -- terrain and loads --------------------------------------------------------------

    def _update_soils(self, X: float, Y: float, psi: float) -> None:
        """Look up the soil under each wheel's contact point (world frame)."""
        c, s = math.cos(psi), math.sin(psi)
        soil_at = self.terrain.soil_at
        for i in range(4):
            xi, yi = self._px[i], self._py[i]
            soil = soil_at(X + c * xi - s * yi, Y + s * xi + c * yi)
            if soil is not self._soil[i]:
                j = self._soils.index(soil)
                self._soil[i] = soil
                self._soil_idx[i] = j
                self._consts[i] = self._static_consts[j]
                self._wheels.set_constants(i, self._consts[i])

    def _update_loads(self) -> None:
        """Quasi-static load transfer from the last sub-step's body acceleration.

        ``F_n,i = F_n0 - M h_G (x_i a_x / (4 a^2) + y_i a_y / (4 b^2))``: accelerating
        forward (a_x > 0) loads the rear wheels (x_i = -a), accelerating to the left
        (a_y > 0, a left turn) loads the right wheels (y_i = -b). The four loads still
        sum to ``M g``. Each is clipped to [0, 4 F_n0] and rounded to
        :data:`LOAD_QUANTUM` so that its patch comes from the per-load cache.
        """
        ax = self._ax
        ay = self._ay
        f0 = self._Fn0
        fmax = 4.0 * f0
        q = LOAD_QUANTUM
        cx = self._load_cx
        cy = self._load_cy
        consts = self._consts
        for i in range(4):
            fn = f0 + cx[i] * ax + cy[i] * ay
            fn = 0.0 if fn < 0.0 else (fmax if fn > fmax else fn)
            j = self._soil_idx[i]
            key = round(fn / q)
            c = self._load_consts[j].get(key)
            if c is None:
                c = self._wheels.constants(self._models[j].patch(q * key))
                self._load_consts[j][key] = c
            if c is not consts[i]:
                consts[i] = c
                self._wheels.set_constants(i, c)

    # -- stepping -----------------------------------------------------------------------

    @property
    def t(self) -> float:
        """Current time [s]."""
        return self._t0 + self._k * self._h

    def step(self, torques: Sequence[float] | NDArray[np.float64]) -> None:
        """Advance the plant by dt under four motor torques.

        Parameters
        ----------
        torques : sequence or array of 4 floats
            Motor torques Gamma_1..4 [N m], wheels in the order of ``docs/theory.md``;
            each is saturated at ``+-vehicle.torque_limit``.

        Raises
        ------
        ParameterError
            If ``torques`` is not four finite numbers.
        SimulationError
            If the state would become NaN or inf or leave :class:`SanityLimits`. The
            plant stays at the last good state, carried by the error as ``last_state``.
        """
        g = _check_torques(torques)
        lim = self._tau_max
        g1, g2, g3, g4 = g
        gam: tuple[float, ...] = g
        if not (-lim <= g1 <= lim and -lim <= g2 <= lim and -lim <= g3 <= lim
                and -lim <= g4 <= lim):  # saturate at the torque limit
            gam = tuple(lim if gi > lim else (-lim if gi < -lim else gi) for gi in g)
        if not self._uniform:
            bs = self._bs
            self._update_soils(bs[0], bs[1], bs[2])
        if self.substeps == 1:
            self._substep(gam)
        else:
            for _ in range(self.substeps):
                self._substep(gam)

    def _read_body(self) -> None:
        """Read the body (at reset; each sub-step reads it after pymunk's step)."""
        self._store_body(*self._cp.read())

    def _store_body(self, X: float, Y: float, psi: float, vxw: float, vyw: float,
                    r: float) -> None:
        """``_bs`` = (X, Y, psi, u, w, r), ``_cs`` = (cos psi, sin psi), with (u, w) G's
        velocity in the body frame [m/s], from a world-frame reading of the body."""
        c = math.cos(psi)
        sn = math.sin(psi)
        self._bs = (X, Y, psi, c * vxw + sn * vyw, c * vyw - sn * vxw, r)
        self._cs = (c, sn)

    def _substep(self, gam: tuple[float, ...]) -> None:
        _, _, _, u, w, r = self._bs
        c, sn = self._cs
        if self.load_transfer:
            self._update_loads()
        ws = self._wheels
        # The wheels, the divergence check of the state this sub-step would produce and
        # the world-frame resultant, compiled (wheel_kernel.plant_substep).
        fxw, fyw, MZ, ax, ay, bad = plant_substep(
            ws.consts, ws.geo, ws.prm, self._body_prm, u, w, r, c, sn, gam, ws.st, ws.st_n
        )
        if bad >= 0:
            self._diverged(self._problem(bad, u, w, r, ax, ay, MZ))
        # The force [N] and the moment [N m], then pymunk steps the body by h; the body
        # is read once, here, for the next sub-step, measure() and log_values().
        self._store_body(*self._cp.step_and_read(fxw, fyw, MZ, self._h))
        ws.st, ws.st_n = ws.st_n, ws.st  # commit (inline _WheelSet.commit)
        self._ax = ax
        self._ay = ay
        self._k += 1
        self._snapshot = None

    def _problem(
        self, bad: int, u: float, w: float, r: float, ax: float, ay: float, MZ: float
    ) -> str:
        """What ``plant_substep``'s code ``bad`` means, in words."""
        if bad < 4:
            rim = abs(self._R * self._wheels.st_n[0, bad])
            return f"wheel {bad + 1} rim speed |R omega| = {rim:.6g} m/s"
        h = self._h
        if bad == 4:
            return f"body speed {math.hypot(u + h * ax, w + h * ay):.6g} m/s"
        return f"yaw rate {r + h * MZ / self._Iz:.6g} rad/s"

    def _diverged(self, what: str) -> None:
        lim = self.limits
        raise SimulationError(
            f"the simulation diverged after t = {self.t:.6g} s: {what} (bounds: "
            f"{lim.body_speed:g} m/s body, {lim.rim_speed:g} m/s rim, "
            f"{lim.yaw_rate:g} rad/s yaw); the plant is left at the last good state",
            last_state=self.state,
        )

    # -- outputs ------------------------------------------------------------------------

    def _slips(self, u: float, r: float, omega: Sequence[float]) -> list[float]:
        """The four wheels' slips (Eq. 1 corrected) at body speed u, yaw rate r and spin
        rates omega."""
        R = self._R
        py = self._py
        floor = self.slip_floor
        return [slip_scalar(u - r * py[i], R * omega[i], floor) for i in range(4)]

    @property
    def state(self) -> SimState:
        """Immutable snapshot of the current state (built on first access after a step)."""
        snap = self._snapshot
        if snap is not None:
            return snap
        X, Y, psi, u, w, r = self._bs
        omega, dl, ft, fx, fy = self._wheels.st.tolist()
        cs = self._consts
        # One read-only (8, 4) block; the snapshot's arrays are views of its rows.
        block = np.array(
            [
                *omega,
                *self._slips(u, r, omega),
                *dl,
                *fx,
                *fy,
                *ft,
                *[c[8] for c in cs],
                *[c[9] for c in cs],
            ],
            dtype=float,
        ).reshape(8, 4)
        block.setflags(write=False)
        snap = _new_state(
            self.t, X, Y, psi, u, w, r,
            block[0], block[1], block[2], block[3:5].T, block[5], block[6], block[7],
        )
        self._snapshot = snap
        return snap

    #: Names of :meth:`log_values`, in order (wheel blocks ``name_1 .. name_4``).
    LOG_FIELDS: tuple[str, ...] = (
        "x", "y", "psi", "vx", "vy", "yaw_rate",
        *(f"{name}_{i}" for name in ("omega", "slip", "d_l", "force_x", "force_y")
          for i in range(1, 5)),
    )

    def log_values(self) -> list[float]:
        """The current state as plain floats, in the order of :attr:`LOG_FIELDS`.

        The closed-loop host logs this at every control step; it holds the same values as
        :attr:`state` (pose, body velocity, then per wheel the spin rate, slip, lateral
        displacement, drawbar pull and lateral force) without building arrays.
        """
        buf = self._log_buf
        self.log_into(buf, 0)
        return buf.tolist()

    def log_into(self, row: NDArray[np.float64], start: int) -> None:
        """Write :meth:`log_values` into ``row[start : start + len(LOG_FIELDS)]`` (a
        float64 array), in one compiled call (the closed-loop host's log)."""
        X, Y, psi, u, w, r = self._bs
        ws = self._wheels
        plant_log(ws.st, ws.geo, ws.prm, X, Y, psi, u, w, r, row, start)

    def measure(self) -> Measurement:
        """What the rover's sensors report now (see :mod:`planar_sim.sensors`).

        Returns
        -------
        Measurement
            Encoder speeds, Doppler ground velocity (body frame), yaw rate and pose,
            through the :class:`SensorModel` given at construction.
        """
        X, Y, psi, u, w, r = self._bs
        if self._ideal_sensors:  # SensorModel.read's ideal branch, without the call
            return _tuple_new(  # type: ignore[no-any-return]
                Measurement, (self.t, X, Y, psi, u, w, r, self._wheels.st[0].copy())
            )
        return self.sensors.read(
            self._rng,
            self.t,
            X,
            Y,
            psi,
            u,
            w,
            r,
            self._wheels.st[0],
        )


# ---------------------------------------------------------------------------------------
# One wheel in straight-line motion
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class OneWheelState:
    """Snapshot of :class:`OneWheelSimulator`.

    Attributes
    ----------
    t : float
        Time [s].
    x : float
        Distance travelled [m].
    v : float
        Speed of the wheel centre [m/s].
    omega : float
        Spin rate [rad/s].
    slip : float
        Slip rate at this state [-] (``slip_ratio(v, R omega)``).
    traction : float
        Raw traction F_t [N] applied over the last sub-step.
    drawbar_pull : float
        Net longitudinal force ``F_t - R_r`` [N] applied over the last sub-step.
    sinkage : float
        Static sinkage [m].
    """

    t: float
    x: float
    v: float
    omega: float
    slip: float
    traction: float
    drawbar_pull: float
    sinkage: float


class OneWheelSimulator:
    """A single wheel carrying a quarter of the vehicle, in straight-line motion.

    The paper's Fig. 10 set-up (a slip step response from rest). The wheel law is the
    four-wheel :class:`Simulator`'s (same spin update, same rolling-resistance stick
    law); the carried mass moves as pymunk moves the body (Chipmunk's order: the
    position with the speed at the start of the sub-step, then the speed with the
    force). No pymunk.

    Parameters
    ----------
    vehicle : VehicleParams
        Wheel radius, spin inertia J, torque limit; the default mass.
    soil : Soil
        The soil.
    dt : float
        Step [s], ``dt > 0`` (default 1 ms).
    mass : float or None
        Carried mass [kg]; default ``(m_c + 4 m_r) / 4``. The normal load is
        ``mass * g`` (Eq. 21 for the default).
    substeps : int
        Sub-steps per step (default 1).
    slip_floor : float
        Speed floor of the slip denominator [m/s].
    limits : SanityLimits
        Divergence bounds (body and rim speeds are used).
    """

    def __init__(
        self,
        vehicle: VehicleParams,
        soil: Soil,
        dt: float = 1e-3,
        *,
        mass: float | None = None,
        substeps: int = 1,
        slip_floor: float = SLIP_SPEED_FLOOR,
        limits: SanityLimits | None = None,
        **unknown: Any,
    ) -> None:
        o = "OneWheelSimulator"
        _reject_unknown(
            o, unknown, ("vehicle", "soil", "dt", "mass", "substeps", "slip_floor", "limits")
        )
        if not isinstance(vehicle, VehicleParams):
            raise ParameterError(f"{o}.vehicle = {vehicle!r}: expected a VehicleParams")
        if not isinstance(soil, Soil):
            raise ParameterError(f"{o}.soil = {soil!r}: expected a qprover.terramechanics.Soil")
        self.vehicle = vehicle
        self.soil = soil
        self.dt = check_range(o, "dt", dt, gt=0.0, unit="s")
        self.mass = (
            vehicle.total_mass / 4.0
            if mass is None
            else check_range(o, "mass", mass, gt=0.0, unit="kg")
        )
        self.substeps = _check_int(o, "substeps", substeps, 1)
        self.slip_floor = check_range(o, "slip_floor", slip_floor, gt=0.0, unit="m/s")
        limits = SanityLimits() if limits is None else limits
        if not isinstance(limits, SanityLimits):
            raise ParameterError(f"{o}.limits = {limits!r}: expected a SanityLimits")
        self.limits = limits
        self._h = self.dt / self.substeps
        self.patch = ContactModel(soil, vehicle.wheel).patch(self.mass * GRAVITY)
        self._wheels = _WheelSet(
            [0.0],
            [0.0],
            R=vehicle.radius,
            J=vehicle.J,
            h=self._h,
            floor=self.slip_floor,
            m_stick=_STICK_FACTOR * self.mass,
            relax_law=0,
            L_fixed=None,
            cap=5.0,
            rim_limit=limits.rim_speed,
        )
        self._consts = [self._wheels.constants(self.patch)]
        self._wheels.set_constants(0, self._consts[0])
        self.reset()

    def reset(
        self,
        *,
        x: float = 0.0,
        v: float = 0.0,
        omega: float = 0.0,
        t: float = 0.0,
        **unknown: Any,
    ) -> None:
        """Put the wheel at position x [m], speed v [m/s], spin omega [rad/s], time t [s]."""
        o = "OneWheelSimulator.reset"
        _reject_unknown(o, unknown, ("x", "v", "omega", "t"))
        self._x = check_finite(o, "x", x)
        self._v = check_finite(o, "v", v)
        self._wheels.reset([check_finite(o, "omega", omega)], [0.0])
        self._t0 = check_finite(o, "t", t)
        self._k = 0

    @property
    def t(self) -> float:
        """Current time [s]."""
        return self._t0 + self._k * self._h

    def step(self, torque: float) -> None:
        """Advance by dt under the motor torque [N m] (saturated at the torque limit).

        Raises
        ------
        ParameterError
            If ``torque`` is not a finite number.
        SimulationError
            If the state would leave the sanity limits (the wheel stays at the last
            good state, carried by the error).
        """
        if isinstance(torque, bool) or not isinstance(torque, float | int | np.floating):
            raise ParameterError(f"torque = {torque!r}: expected a finite number [N m]")
        g = float(torque)
        if not math.isfinite(g):
            raise ParameterError(f"torque = {torque!r} is not finite: expected [N m]")
        lim = self.vehicle.torque_limit
        gam = (lim if g > lim else (-lim if g < -lim else g),)
        h = self._h
        vmax = self.limits.body_speed
        wheels = self._wheels
        for _ in range(self.substeps):
            v = self._v
            fx, _, _, bad = wheels.advance(v, 0.0, 0.0, gam)
            v1 = v + h * fx / self.mass
            if not abs(v1) < vmax:
                bad = bad or f"speed v = {v1:.6g} m/s"
            if bad:
                raise SimulationError(
                    f"the one-wheel simulation diverged after t = {self.t:.6g} s: {bad}",
                    last_state=self.state,
                )
            wheels.commit()
            self._x += h * v  # Chipmunk's order: the position first, with the old speed,
            self._v = v1  # then the speed
            self._k += 1

    @property
    def state(self) -> OneWheelState:
        """Snapshot of the current state."""
        R = self.vehicle.radius
        (omega,), _, (ft,), (fx,), _ = self._wheels.st.tolist()
        return OneWheelState(
            t=self.t,
            x=self._x,
            v=self._v,
            omega=omega,
            slip=slip_ratio(self._v, R * omega, floor=self.slip_floor),
            traction=ft,
            drawbar_pull=fx,
            sinkage=self.patch.z,
        )
