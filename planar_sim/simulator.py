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

The package's other modules hold the parts: the wheels' states and law
(:mod:`planar_sim.wheel_set`, compiled in :mod:`planar_sim.wheel_kernel`), the pymunk
body handles (:mod:`planar_sim.body`), the shared options and checks, among them
:class:`SanityLimits` (:mod:`planar_sim.options`), the kernels' array layouts
(:mod:`planar_sim.layout`), and the one-wheel rig of the paper's Fig. 10
(:mod:`planar_sim.one_wheel`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import pymunk
from numpy.typing import NDArray

from qprover.compiled import entry_point
from qprover.measurement import Measurement
from qprover.terramechanics import SLIP_SPEED_FLOOR, ContactModel, Soil, WongReece, slip_scalar
from qprover.validation import check_choice, check_finite, check_instance, check_range
from qprover.vehicle import VehicleParams

from .body import BodyAccess, ChipmunkMemoryBody, chipmunk_lib, open_body
from .errors import SimulationError
from .layout import WHEEL_MODELS, BodyPrm, WheelConst, WheelState
from .options import (
    SanityLimits,
    check_body_access,
    check_cap,
    check_int,
    check_relaxation,
    check_torques,
    four_floats,
    make_rng,
    reject_unknown,
)
from .sensors import SensorModel
from .substep import (
    FUSED_SUBSTEP,
    SubstepArgs,
    read_body_frame,
    substep_args,
    wheels_and_drive,
)
from .terrain import Terrain
from .wheel_kernel import plant_log, plant_substep
from .wheel_set import RELAXATION_CODES, STICK_FACTOR, RelaxationLaw, WheelSet, wong_reece_row

__all__ = [
    "LOAD_QUANTUM",
    "PlantParts",
    "SanityLimits",
    "SimState",
    "Simulator",
]

#: Step [N] to which normal loads are rounded under load transfer, so that the contact
#: patches (sinkage, contact length, F_m ...) come from a cache instead of a root solve.
LOAD_QUANTUM = 0.01

_tuple_new = tuple.__new__  # builds a named tuple without its Python-level __new__
#: The methods a host's compiled loop stands in for (Simulator.plant_parts).
_LOOP_METHODS = frozenset({"step", "measure", "log_into"})

_OMEGA = int(WheelState.OMEGA)  # the wheel speeds' row (an int: cheaper to index)


class PlantParts(NamedTuple):
    """:meth:`Simulator.plant_parts`: the sub-step's fixed arguments, the pymunk space's
    address (an integer, for ``cpSpaceStep``), the sub-step h [s], the motor torque
    limit [N m] and the wheel set (its ``st`` and ``st_n`` arrays)."""

    sub: SubstepArgs
    space: int
    h: float
    torque_limit: float
    wheels: WheelSet


# ---------------------------------------------------------------------------------------
# Parameters and snapshots
# ---------------------------------------------------------------------------------------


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
        Sinkage z_i [m] of each wheel: the static one of Eq. 2 under its current load and
        soil, or on the Wong-Reece plant the one solved at its slip and load.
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
    body_access : {"memory", "functions", "api"}
        How the pymunk body is read and driven (``planar_sim.body``; the trajectory is
        bit-identical in every case): ``"memory"`` (default) in the cpBody struct's
        memory once its layout is verified (a cached check, run at the first
        simulator), falling back to ``"functions"`` if the check fails;
        ``"functions"`` through Chipmunk's C functions; ``"api"`` through pymunk's
        public API. :attr:`body_access_used` says which one is in use.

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
        "body_access",
        "wheel_model",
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
        body_access: BodyAccess = "memory",
        wheel_model: str = "bekker-janosi",
        **unknown: Any,
    ) -> None:
        o = "Simulator"
        reject_unknown(o, unknown, ("vehicle", "terrain", "dt", *self._OPTIONS))
        check_instance(o, "vehicle", vehicle, VehicleParams, "a VehicleParams")
        self.vehicle = vehicle
        self.terrain = Terrain.coerce(terrain)
        self.dt = check_range(o, "dt", dt, gt=0.0, unit="s")
        self.substeps = check_int(o, "substeps", substeps, 1)
        check_instance(o, "load_transfer", load_transfer, bool, "a bool")
        self.load_transfer = load_transfer
        self.cg_height = check_range(o, "cg_height", cg_height, gt=0.0, unit="m")
        sensors = SensorModel.ideal() if sensors is None else sensors
        check_instance(o, "sensors", sensors, SensorModel, "a SensorModel")
        self.sensors = sensors
        self._ideal_sensors = sensors.is_ideal  # measure() then skips SensorModel.read
        self._rng, self._seed_seq = make_rng(seed)
        self.lateral_relaxation = check_relaxation(o, lateral_relaxation)
        self.relaxation_length = (
            None
            if relaxation_length is None
            else check_range(o, "relaxation_length", relaxation_length, gt=0.0, unit="m")
        )
        self.lateral_cap = check_cap(o, lateral_cap)
        self.slip_floor = check_range(o, "slip_floor", slip_floor, gt=0.0, unit="m/s")
        limits = SanityLimits() if limits is None else limits
        check_instance(o, "limits", limits, SanityLimits, "a SanityLimits")
        self.limits = limits
        self.body_access = check_body_access(o, body_access)
        self.wheel_model = check_choice(o, "wheel_model", wheel_model, sorted(WHEEL_MODELS))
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
        m_s = STICK_FACTOR * min(self._M / 4.0, self._Iz / (4.0 * v.b * v.b))
        self._wheels = WheelSet(
            self._px,
            self._py,
            R=self._R,
            J=self._J,
            h=self._h,
            floor=self.slip_floor,
            m_stick=m_s,
            relax_law=RELAXATION_CODES[self.lateral_relaxation],
            L_fixed=self.relaxation_length,
            cap=self.lateral_cap,
            rim_limit=limits.rim_speed,
            model=WHEEL_MODELS[wheel_model],
        )
        # Load transfer of each wheel per unit body acceleration [N / (m/s^2)].
        mh = self._M * self.cg_height
        self._load_cx = [-mh * xi / (4.0 * v.a * v.a) for xi in self._px]
        self._load_cy = [-mh * yi / (4.0 * v.b * v.b) for yi in self._py]

        # Wheel-soil constants, cached per soil: the ContactModel, the constants at the
        # static load (Eq. 21) and, under load transfer, per quantised load.
        self._soils = self.terrain.soils  # index 0: the default soil
        self._models = [ContactModel(soil, v.wheel) for soil in self._soils]
        # The Wong-Reece plant: each soil's stress-integration parameters, checked to carry
        # the heaviest load the wheels can see (ParameterError naming it otherwise).
        self._wr_rows: list[NDArray[np.float64] | None] = [None] * len(self._soils)
        if wheel_model == "wong-reece":
            heaviest = 4.0 * self._Fn0 if load_transfer else self._Fn0
            for j, soil in enumerate(self._soils):
                WongReece(soil, v.wheel).solve(1.0, heaviest)  # raises if it sinks
                self._wr_rows[j] = wong_reece_row(soil, v.wheel)
        self._static_consts = [
            self._wheels.constants(cm.patch(self._Fn0), self._wr_rows[j])
            for j, cm in enumerate(self._models)  # raises if a soil cannot carry it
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
        # plant_substep's body constants (planar_sim.layout).
        self._body_prm = BodyPrm.pack(
            h=self._h, m=self._M, i_z=self._Iz, v2_max=self._v2_max, r_max=self._r_max
        )
        self._cp = open_body(self._space, self._body, self.body_access)
        # The sub-step kernel's compiled entry for these arrays (all owned here, all
        # C-contiguous float64): no dispatch on each of the loop's calls.
        ws = self._wheels
        self._plant_substep = entry_point(
            plant_substep, ws.consts, ws.geo, ws.prm, self._body_prm, 0.0, 0.0, 0.0, 1.0,
            0.0, (0.0, 0.0, 0.0, 0.0), ws.st, ws.st_n)
        self._plant_log = entry_point(
            plant_log, ws.st, ws.geo, ws.prm, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
            self._log_buf, 0)
        # The memory body: the sub-step in two kernels around cpSpaceStep (substep).
        self._fused_sub: SubstepArgs | None = None
        if isinstance(self._cp, ChipmunkMemoryBody) and FUSED_SUBSTEP:
            view, self._space_step, self._space_ptr = self._cp.parts()
            self._fused_sub = substep_args(ws.consts, ws.geo, ws.prm, self._body_prm, view)
            self._wheels_and_drive = entry_point(
                wheels_and_drive, self._fused_sub, 0.0, 0.0, 0.0, 1.0, 0.0,
                (0.0, 0.0, 0.0, 0.0), ws.st, ws.st_n)
            self._read_frame = entry_point(read_body_frame, self._fused_sub)
            _, ffi = chipmunk_lib()
            self._space_address = int(ffi.cast("uintptr_t", self._space_ptr))

        self.reset()

    def __reduce__(self) -> tuple[Any, ...]:
        # Without this, pickle and copy fail deep in cffi or numba with a message that
        # names neither the simulator nor a way out.
        raise TypeError(
            "a Simulator cannot be copied or pickled: it holds a pymunk space and compiled "
            "views of its memory. Build another from the same arguments (or send the "
            "Scenario and build it where it runs, as the sweeps do)")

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
        reject_unknown(
            o, unknown, ("x", "y", "psi", "vx", "vy", "yaw_rate", "wheel_speeds", "d_l", "t")
        )
        x = check_finite(o, "x", x)
        y = check_finite(o, "y", y)
        psi = check_finite(o, "psi", psi)
        vx = check_finite(o, "vx", vx)
        vy = check_finite(o, "vy", vy)
        yaw_rate = check_finite(o, "yaw_rate", yaw_rate)
        t = check_finite(o, "t", t)
        omegas = four_floats(o, "wheel_speeds", wheel_speeds)  # [rad/s]
        dls = four_floats(o, "d_l", d_l)  # [m]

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
                c = self._wheels.constants(self._models[j].patch(q * key), self._wr_rows[j])
                self._load_consts[j][key] = c
            if c is not consts[i]:
                consts[i] = c
                self._wheels.set_constants(i, c)

    @property
    def body_access_used(self) -> BodyAccess:
        """How the body is reached: ``body_access``, or what it fell back to
        (``"functions"`` if the memory layout could not be verified or the space can
        sleep, ``"api"`` if pymunk's cffi ``lib`` lacks Chipmunk's functions)."""
        return self._cp.kind  # type: ignore[return-value]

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
        g = check_torques(torques)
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
        sub = self._fused_sub
        if sub is not None:  # the memory body: substep's two kernels, the same arithmetic
            MZ, ax, ay, bad = self._wheels_and_drive(sub, u, w, r, c, sn, gam, ws.st,
                                                     ws.st_n)
            if bad >= 0:
                self._diverged(self._problem(bad, u, w, r, ax, ay, MZ))
            self._space_step(self._space_ptr, self._h)
            self._bs, self._cs = self._read_frame(sub)
        else:
            # The wheels, the divergence check of the state this sub-step would produce
            # and the world-frame resultant, compiled (wheel_kernel.plant_substep).
            fxw, fyw, MZ, ax, ay, bad = self._plant_substep(
                ws.consts, ws.geo, ws.prm, self._body_prm, u, w, r, c, sn, gam, ws.st,
                ws.st_n)
            if bad >= 0:
                self._diverged(self._problem(bad, u, w, r, ax, ay, MZ))
            # The force [N] and the moment [N m], then pymunk steps the body by h; the
            # body is read once, here, for the next sub-step, measure() and log_values().
            self._store_body(*self._cp.step_and_read(fxw, fyw, MZ, self._h))
        ws.st, ws.st_n = ws.st_n, ws.st  # commit (inline WheelSet.commit)
        self._ax = ax
        self._ay = ay
        self._k += 1
        self._snapshot = None

    # -- the host's compiled loop (planar_sim.compiled_loop) -------------------------

    def plant_parts(self) -> PlantParts | None:
        """What a compiled loop needs to step this plant itself, or None where it cannot.

        It can with the memory body (``body_access_used == "memory"``, compiled), one
        sub-step per step, a uniform soil, no load transfer, ideal sensors, and
        :meth:`step`, :meth:`measure` and :meth:`log_into` not replaced on the instance
        (a wrapper that must see each call): then a
        step is :func:`~planar_sim.substep.wheels_and_drive`, ``cpSpaceStep`` and
        :func:`~planar_sim.substep.read_body_frame`, and a measurement is the body's
        state. Between its calls the loop hands the state back with
        :meth:`commit_state`.
        """
        sub = self._fused_sub
        if (sub is None or self.substeps != 1 or not self._uniform or self.load_transfer
                or not self._ideal_sensors
                or not _LOOP_METHODS.isdisjoint(vars(self))):  # a wrapper must see each call
            return None
        return PlantParts(sub, self._space_address, self._h, self._tau_max, self._wheels)

    def read_state_into(self, f: NDArray[np.float64]) -> None:
        """The body's state into ``f[0:10]``: X, Y [m], psi [rad], u, w [m/s], r
        [rad/s] (as :meth:`measure` reports them), cos psi, sin psi, and the last
        sub-step's body-frame acceleration a_x, a_y [m/s^2]."""
        f[0:6] = self._bs
        f[6:8] = self._cs
        f[8] = self._ax
        f[9] = self._ay

    def commit_state(self, f: NDArray[np.float64], substeps: int, swapped: bool) -> None:
        """Take back the state a compiled loop left in ``f`` (:meth:`read_state_into`'s
        layout) after ``substeps`` sub-steps; ``swapped``: the wheel set's state and its
        scratch ended swapped."""
        if substeps:
            X, Y, psi, u, w, r, c, sn, ax, ay = f[0:10].tolist()
            self._bs = (X, Y, psi, u, w, r)
            self._cs = (c, sn)
            self._ax = ax
            self._ay = ay
            self._k += substeps
            self._snapshot = None
        if swapped:
            ws = self._wheels
            ws.st, ws.st_n = ws.st_n, ws.st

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
        st = self._wheels.st.tolist()
        omega, dl, ft, fx, fy = (st[WheelState.OMEGA], st[WheelState.D_L], st[WheelState.F_T],
                                 st[WheelState.DP], st[WheelState.F_L])
        cs = self._consts
        sinkage = (st[WheelState.Z] if self.wheel_model == "wong-reece"
                   else [c[WheelConst.Z] for c in cs])
        # One read-only (8, 4) block; the snapshot's arrays are views of its rows.
        block = np.array(
            [
                *omega,
                *self._slips(u, r, omega),
                *dl,
                *fx,
                *fy,
                *ft,
                *sinkage,
                *[c[WheelConst.FN] for c in cs],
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
        log = self._plant_log if row.flags.c_contiguous else plant_log  # entry_point's rule
        log(ws.st, ws.geo, ws.prm, X, Y, psi, u, w, r, row, start)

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
                Measurement,
                (self.t, X, Y, psi, u, w, r, self._wheels.st[_OMEGA].copy()),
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
            self._wheels.st[_OMEGA],
        )
