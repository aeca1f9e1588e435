"""The trajectory controller of Section III-B: Eqs. 8-12.

From the measured state and the reference it computes the desired body wrench
F* = (F_X*, M_psi*) (Eq. 7):

* speed, Eqs. 8 and 11: ``e_v = v* - v``, ``F_X* = k_pX e_v + k_iX int e_v``, with v the
  measured forward speed ``vx`` of the centre of mass in the body frame (the Doppler
  radar's reading, Section III-C);
* heading, Eqs. 9, 10 and 12: ``psi~ = psi_ref - atan(k_f d)`` (Eq. 10, d the signed
  distance to the path, > 0 to the left), ``e_psi = wrap(psi~ - psi)`` in (-pi, pi],
  ``M_psi* = k_ppsi e_psi + k_ipsi int e_psi + k_dpsi de_psi/dt``.

``psi_ref`` is the path heading at the vehicle's foot point (``heading="path"``, the
default: the heading of the point that defines d, a path-following reading of Fig. 8)
or the heading of the time-law reference point psi*(t) (``heading="time"``). With the
time-law heading, a vehicle that lags behind its reference turns before it reaches a
bend; with the path heading it turns where the path does.

The derivative ``de_psi/dt`` is analytic, not a finite difference of a noisy angle:
``de_psi/dt = dpsi~/dt - r`` with r the measured yaw rate, and

* ``dpsi_ref/dt = kappa(s_p) ds_p/dt``, ``ds_p/dt = (v_w . T) / (1 - kappa d)`` for the
  path heading (foot point s_p, world velocity v_w, tangent T), or ``kappa(s*) v*`` for
  the time-law heading;
* ``d atan(k_f d)/dt = k_f (v_w . N) / (1 + (k_f d)^2)`` (N the left normal).

Anti-windup, two mechanisms:

* clamping: both integrators are held so that their contribution stays within
  ``i_limit_X`` [N] and ``i_limit_psi`` [N m] (forward-Euler integration at the
  control rate);
* conditional integration (optional): :meth:`TrajectoryController.step` takes
  ``hold=True`` when the layer below reported on the previous period that it could not
  deliver F* (the allocation sat on a bound, a slip was capped, or a torque was
  clipped); the integrators then keep their value. The stacks do this only with
  ``integrator_hold=True`` (default False, as the paper): with the pseudo-inverse
  allocation, the wound-up speed integral is what frees a rover stuck at rest with a
  heading error (it cannot pivot on this soil, ``docs/theory.md``), and holding it
  left the rover stuck (``docs/control.md``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..angles import wrap_angle
from ..errors import ParameterError
from ..measurement import Measurement
from ..trajectory.base import Reference
from ..validation import check_fields, check_range, replace_fields
from . import kernels
from .kernels import TrackingOut, TrackingPrm

__all__ = ["TrackingGains", "TrajectoryController", "wrap_angle"]


@dataclass(frozen=True)
class TrackingGains:
    """Gains of the trajectory controller (Eqs. 10-12), SI units.

    The paper gives none. The defaults are tuned for the paper's rover (m = 18 kg,
    I_z = 1.52 kg m^2) on the paper's sand; ``docs/theory.md`` warns that the
    closed-loop verdicts depend on them, so every study should state its gains and
    vary them (see ``docs/control.md``).

    Parameters
    ----------
    k_pX : float
        Speed proportional gain [N/(m/s)]. 45 gives a speed-loop bandwidth of about
        k_pX / m = 2.5 rad/s.
    k_iX : float
        Speed integral gain [N/m] (PI zero at k_iX / k_pX = 0.67 rad/s).
    k_ppsi : float
        Heading proportional gain [N m/rad]; with I_z = 1.52 kg m^2, 15 gives a natural
        frequency of about sqrt(15 / 1.52) = 3.1 rad/s (the wheels' lateral forces add
        yaw resistance on top). Much stiffer heading loops (30 with k_f = 2) stalled the
        model-based stack in the paper's bend (``docs/control.md``).
    k_ipsi : float
        Heading integral gain [N m/(rad s)].
    k_dpsi : float
        Heading derivative gain [N m s/rad]: 8 (damping ratio about 0.84 on the bare
        inertia): a moderate damping, at which the baseline fails on the bend
        (``docs/results.md``).
    k_f : float
        Distance gain of Eq. 10 [1/m]: the heading correction is atan(k_f d).
    i_limit_X : float
        Largest |k_iX int e_v| [N] (anti-windup clamp).
    i_limit_psi : float
        Largest |k_ipsi int e_psi| [N m] (anti-windup clamp).
    """

    k_pX: float = 45.0
    k_iX: float = 30.0
    k_ppsi: float = 15.0
    k_ipsi: float = 4.0
    k_dpsi: float = 8.0
    k_f: float = 2.0
    i_limit_X: float = 60.0
    i_limit_psi: float = 5.0

    def __post_init__(self) -> None:
        units = {"k_pX": "N s/m", "k_iX": "N/m", "k_ppsi": "N m/rad", "k_ipsi": "N m/(rad s)",
                 "k_dpsi": "N m s/rad", "k_f": "1/m", "i_limit_X": "N", "i_limit_psi": "N m"}
        check_fields(self, {k: dict(ge=0.0, unit=u) for k, u in units.items()})

    def replace(self, **changes: Any) -> TrackingGains:
        """Return a copy with some gains changed (validated again)."""
        return replace_fields(self, changes)  # type: ignore[no-any-return]


def _value(index: int, doc: str) -> property:
    """A read-only float attribute over ``TrajectoryController.values[index]``."""
    return property(lambda self: float(self._kout[index]), doc=doc)


class TrajectoryController:
    """Eqs. 8-12: measured state and reference to the desired wrench (F_X*, M_psi*).

    Parameters
    ----------
    gains : TrackingGains, optional
        The gains (default :class:`TrackingGains()`).
    rate_hz : float
        Control rate [Hz]; the integrators step by ``1 / rate_hz``.
    heading : str
        ``"path"`` (default): psi_ref is the path heading at the foot point;
        ``"time"``: psi_ref is psi*(t) of the time-law reference point.
    compiled : bool
        On a reference with a compiled form (a
        :class:`~qprover.trajectory.reference.PathReference` of built-in segments), run
        the step as one compiled kernel (:func:`qprover.control.kernels.tracking_step`,
        the same arithmetic); default True. Other references use the interpreted step.

    Attributes
    ----------
    e_v, e_psi, e_psi_dot, d, psi_tilde, v_ref, s_arc, F_X, M_psi : float
        What the last :meth:`step` computed: speed error [m/s], heading error [rad],
        its rate [rad/s], signed distance [m], modified heading psi~ [rad], reference
        speed [m/s], foot-point arc position [m] and the wrench [N, N m].
    """

    def __init__(
        self,
        gains: TrackingGains | None = None,
        rate_hz: float = 1000.0,
        heading: str = "path",
        compiled: bool = True,
    ) -> None:
        if gains is None:
            gains = TrackingGains()
        if not isinstance(gains, TrackingGains):
            raise ParameterError(f"gains = {gains!r}: expected a TrackingGains")
        if heading not in ("path", "time"):
            raise ParameterError(f"heading = {heading!r}: expected 'path' or 'time'")
        self.gains = gains
        self.rate_hz = check_range("TrajectoryController", "rate_hz", rate_hz, gt=0.0,
                                   le=1e6, unit="Hz")
        self.heading = heading
        self._path_heading = heading == "path"
        self._dt = 1.0 / self.rate_hz
        g = gains
        # Integrator state limits [m] and [rad s] from the contribution limits.
        self._iX_max = g.i_limit_X / g.k_iX if g.k_iX > 0.0 else 0.0
        self._ipsi_max = g.i_limit_psi / g.k_ipsi if g.k_ipsi > 0.0 else 0.0
        self.compiled = bool(compiled)
        # The kernel's gains and its in/out block (see kernels.tracking_step).
        self._kgains = TrackingPrm.pack(
            k_px=g.k_pX, k_ix=g.k_iX, k_ppsi=g.k_ppsi, k_ipsi=g.k_ipsi, k_dpsi=g.k_dpsi,
            k_f=g.k_f, int_e_v_max=self._iX_max, int_e_psi_max=self._ipsi_max, dt=self._dt,
            path_heading=1.0 if self._path_heading else 0.0)
        self._kout = np.zeros(len(TrackingOut))
        self.reset()

    def reset(self) -> None:
        """Zero both integrators and the last-step values."""
        self._kout[:] = 0.0

    # The state and the last step's values live in one array (``values``), which the
    # compiled step updates in place; the attributes read it.
    int_e_v = _value(TrackingOut.INT_E_V, "int e_v dt [m] (speed integrator state)")
    int_e_psi = _value(TrackingOut.INT_E_PSI, "int e_psi dt [rad s] (heading integrator state)")
    F_X = _value(TrackingOut.F_X, "desired forward force F_X* [N] (Eq. 11)")
    M_psi = _value(TrackingOut.M_PSI, "desired yaw moment M_psi* [N m] (Eq. 12)")
    e_v = _value(TrackingOut.E_V, "speed error [m/s] (Eq. 8)")
    e_psi = _value(TrackingOut.E_PSI, "heading error [rad] (Eq. 9)")
    e_psi_dot = _value(TrackingOut.E_PSI_DOT, "heading error rate [rad/s]")
    d = _value(TrackingOut.D, "signed distance to the path [m]")
    psi_tilde = _value(TrackingOut.PSI_TILDE, "modified heading psi~ [rad] (Eq. 10)")
    v_ref = _value(TrackingOut.V_REF, "reference speed [m/s]")
    s_arc = _value(TrackingOut.S_ARC, "arc position of the foot point [m]")

    def step(
        self, t: float, m: Measurement, ref: Reference, hold: bool = False
    ) -> tuple[float, float]:
        """One control period: return (F_X* [N], M_psi* [N m]).

        Parameters
        ----------
        t : float
            Time [s] (selects the reference point and v*).
        m : Measurement
            The sensors (pose, body velocities, yaw rate).
        ref : Reference
            The reference; its projector is advanced by this call.
        hold : bool
            Keep both integrators at their value this period (conditional
            integration, see the module docstring).
        """
        c = getattr(ref, "compiled", None) if self.compiled else None
        if c is not None:
            return self._step_compiled(t, m, ref, c, hold)
        rp = ref.sample(t)
        pr = ref.project(m.x, m.y)
        out = self._kout
        kernels.tracking_law(m.psi, m.vx, m.vy, m.yaw_rate, bool(hold), rp.v, rp.psi,
                             rp.curvature, pr.psi, pr.curvature, pr.d, pr.s_arc,
                             self._kgains, out)
        return float(out[TrackingOut.F_X]), float(out[TrackingOut.M_PSI])

    @property
    def values(self) -> NDArray[np.float64]:
        """The last step's values as one array, refreshed in place, in the rows of
        :class:`~qprover.control.kernels.TrackingOut` (``int_e_v, int_e_psi, F_X, M_psi,
        e_v, e_psi, e_psi_dot, d, psi_tilde, v_ref, s_arc``)."""
        return self._kout

    def kernel_args(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(gains, out)`` of :func:`~qprover.control.kernels.tracking_step`: the gains
        (:class:`~qprover.control.kernels.TrackingPrm`) and the in/out block
        (:attr:`values`), both owned by this controller and updated in place."""
        return self._kgains, self._kout

    def _step_compiled(
        self, t: float, m: Measurement, ref: Any, c: Any, hold: bool
    ) -> tuple[float, float]:
        """:meth:`step` through :func:`~qprover.control.kernels.tracking_step`."""
        proj = ref.projector
        out = self._kout  # holds the integrators on entry
        # (ints in a Measurement are fine: numba compiles a variant for them)
        s_arc, scanned = kernels.tracking_step(
            t, m.x, m.y, m.psi, m.vx, m.vy, m.yaw_rate, bool(hold), proj.arc_position,
            self._kgains, c.profile, c.segs, c.knots, c.ends, c.gl, out,
        )
        proj.arc_position = s_arc
        if scanned:
            proj.fallbacks += 1
        return float(out[TrackingOut.F_X]), float(out[TrackingOut.M_PSI])
