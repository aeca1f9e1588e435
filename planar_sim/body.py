"""The plant's pymunk body: three handles with one interface, fastest first.

The simulator reads the rover's rigid body once per sub-step and drives it with one
world-frame force and moment; pymunk (Chipmunk) integrates it. Each handle offers

- ``read()``: ``(X, Y, psi, v_x world, v_y world, r)`` [m, m, rad, m/s, m/s, rad/s];
- ``step_and_read(fx, fy, mz, h)``: apply the force [N] and moment [N m], step the
  space by ``h`` [s], and return the new ``read()``.

The handles, chosen by :func:`body_handle` from the simulator's ``body_access`` option
(``"memory"``, ``"functions"`` or ``"api"``; :data:`BODY_ACCESS`):

:class:`ChipmunkMemoryBody`
    Reads the body's position, velocity, angle and spin, and writes its force and
    torque, straight in the ``cpBody`` struct's memory through a NumPy view, and calls
    ``cpSpaceStep`` through pymunk's cffi ``lib``. pymunk's cffi declarations keep the
    struct opaque, so the field offsets are those of Chipmunk 7's ``chipmunk_structs.h``
    (``p`` at float 8, then ``v``, ``f``, ``a``, ``w``, ``t``) and are **verified**
    before first use, once per process (:func:`memory_access_verified`, cached), on a
    throwaway body, both ways: values set through the C setters must read back from
    the view, and values written in the view must read back through the C getters
    (:func:`memory_layout_verified`). Writing ``f`` and ``t`` directly skips the
    ``cpBodyActivate`` of ``cpBodySetForce``, which only matters for sleeping bodies, so
    this handle is used only in a space with sleeping off (pymunk's default). The
    fastest of the three in the closed loop (``docs/simulator.md``, *Speed*).
:class:`ChipmunkBody`
    The same C functions that pymunk's properties and ``Space.step`` call
    (``cpBodyGetPosition``, ``cpSpaceStep`` ...) through pymunk's cffi ``lib``, without
    pymunk's ``Vec2d`` wrapping and Python bookkeeping (faster than the public API).
:class:`PublicBody`
    pymunk's public API (the reference).

The integration is Chipmunk's in every case, and the tests require bit-identical
trajectories from the three (``tests/test_compiled_core.py``).

Importing this module builds no pymunk space: pymunk's cffi ``lib`` is looked up and the
memory layout is checked on the first call of :func:`chipmunk_lib` and
:func:`memory_access_verified` (both cached).
"""

from __future__ import annotations

import functools
import math
from typing import Any, Literal

import numpy as np
import pymunk
from numpy.typing import NDArray

from qprover.compiled import entry_point, jit

__all__ = [
    "BODY_ACCESS",
    "BodyAccess",
    "ChipmunkBody",
    "ChipmunkMemoryBody",
    "PublicBody",
    "body_handle",
    "chipmunk_lib",
    "memory_access_verified",
    "memory_layout_verified",
    "open_body",
    "view_drive",
    "view_read",
]

#: How the simulator reaches its pymunk body (the ``body_access`` option), fastest first:
#: the cpBody memory view, Chipmunk's C functions, pymunk's public API.
BodyAccess = Literal["memory", "functions", "api"]
BODY_ACCESS: tuple[str, ...] = ("memory", "functions", "api")

Reading = tuple[float, float, float, float, float, float]

# Float64 offsets of the cpBody fields in Chipmunk 7 (chipmunk_structs.h): two function
# pointers, m, m_inv, i, i_inv, cog (2), then:
_P, _V, _F, _A, _W, _T = 8, 10, 12, 14, 15, 16
_VIEW_FLOATS = 17


class PublicBody:
    """The body through pymunk's public API."""

    __slots__ = ("body", "space")
    kind = "api"

    def __init__(self, space: pymunk.Space, body: pymunk.Body) -> None:
        self.space = space
        self.body = body

    def read(self) -> Reading:
        b = self.body
        X, Y = b.position
        vx, vy = b.velocity
        return X, Y, b.angle, vx, vy, b.angular_velocity

    def step_and_read(self, fx: float, fy: float, mz: float, h: float) -> Reading:
        self.body.force = (fx, fy)
        self.body.torque = mz
        self.space.step(h)
        return self.read()


class ChipmunkBody:
    """The body through Chipmunk's C functions (pymunk's cffi ``lib``)."""

    __slots__ = ("_body", "_get_a", "_get_p", "_get_v", "_get_w", "_ptr", "_set_f", "_set_t",
                 "_space", "_space_ptr", "_step")
    kind = "functions"

    def __init__(self, space: pymunk.Space, body: pymunk.Body, lib: Any) -> None:
        space.step(0.0)  # lets pymunk run its one-time checks of the added body
        self._space = space  # kept alive with the handle: the pointers below are theirs
        self._body = body
        self._ptr = body._body  # cpBody*
        self._space_ptr = space._space  # cpSpace*
        self._get_p = lib.cpBodyGetPosition
        self._get_a = lib.cpBodyGetAngle
        self._get_v = lib.cpBodyGetVelocity
        self._get_w = lib.cpBodyGetAngularVelocity
        self._set_f = lib.cpBodySetForce
        self._set_t = lib.cpBodySetTorque
        self._step = lib.cpSpaceStep

    def read(self) -> Reading:
        ptr = self._ptr
        p = self._get_p(ptr)
        v = self._get_v(ptr)
        return p.x, p.y, self._get_a(ptr), v.x, v.y, self._get_w(ptr)

    def step_and_read(self, fx: float, fy: float, mz: float, h: float) -> Reading:
        ptr = self._ptr
        self._set_f(ptr, (fx, fy))
        self._set_t(ptr, mz)
        self._step(self._space_ptr, h)
        return self.read()


@jit
def view_read(view: NDArray[np.float64]) -> Reading:
    """(X, Y, psi, v_x, v_y, r) from a cpBody memory view."""
    return view[_P], view[_P + 1], view[_A], view[_V], view[_V + 1], view[_W]


@jit
def view_drive(view: NDArray[np.float64], fx: float, fy: float, mz: float) -> None:
    """The body's force [N] and torque [N m] into a cpBody memory view."""
    view[_F] = fx
    view[_F + 1] = fy
    view[_T] = mz


def _body_view(body: pymunk.Body, ffi: Any) -> NDArray[np.float64]:
    """A float64 view of the first fields of ``body``'s cpBody struct (no copy)."""
    buf = ffi.buffer(ffi.cast("char *", body._body), 8 * _VIEW_FLOATS)
    return np.frombuffer(buf, dtype=np.float64)


class ChipmunkMemoryBody:
    """The body's state read, and its force and torque written, in the cpBody struct's
    memory (layout verified by :func:`memory_layout_verified`); ``cpSpaceStep`` through
    pymunk's cffi ``lib``."""

    __slots__ = ("_body", "_drive", "_read", "_space", "_space_ptr", "_step", "_view")
    kind = "memory"

    def __init__(self, space: pymunk.Space, body: pymunk.Body, lib: Any, ffi: Any) -> None:
        space.step(0.0)  # lets pymunk run its one-time checks of the added body
        self._space = space  # kept alive with the handle: the view is the body's memory
        self._body = body
        self._space_ptr = space._space
        self._step = lib.cpSpaceStep
        self._view = _body_view(body, ffi)
        # the view is this handle's own C-contiguous float64 array: compiled entries
        self._read = entry_point(view_read, self._view)
        self._drive = entry_point(view_drive, self._view, 0.0, 0.0, 0.0)

    def read(self) -> Reading:
        return self._read(self._view)  # type: ignore[no-any-return]

    def step_and_read(self, fx: float, fy: float, mz: float, h: float) -> Reading:
        view = self._view
        self._drive(view, fx, fy, mz)
        self._step(self._space_ptr, h)
        return self._read(view)  # type: ignore[no-any-return]

    def parts(self) -> tuple[NDArray[np.float64], Any, Any]:
        """``(view, cpSpaceStep, cpSpace*)``: the body's memory view (float64, the
        offsets above) and the space's step, for a caller that drives and reads the view
        in its own kernels (``planar_sim.substep``); the handle keeps them alive."""
        return self._view, self._step, self._space_ptr


@functools.cache
def chipmunk_lib() -> tuple[Any, Any]:
    """pymunk's cffi ``(lib, ffi)`` if ``lib`` has the functions the C handles need,
    else ``(None, None)`` (looked up on the first call, then cached)."""
    try:
        from pymunk._chipmunk_cffi import ffi, lib
    except ImportError:  # pragma: no cover - a pymunk without the cffi module
        return None, None
    names = ("cpBodyGetPosition", "cpBodyGetAngle", "cpBodyGetVelocity",
             "cpBodyGetAngularVelocity", "cpBodySetForce", "cpBodySetTorque", "cpSpaceStep",
             "cpBodyGetForce", "cpBodyGetTorque")
    return (lib, ffi) if all(hasattr(lib, n) for n in names) else (None, None)


def memory_layout_verified(lib: Any, ffi: Any) -> bool:
    """Whether the cpBody field offsets of :class:`ChipmunkMemoryBody` hold for this
    pymunk build, checked both ways on a throwaway body with distinct values."""
    if lib is None or ffi is None:
        return False
    try:
        space = pymunk.Space()
        body = pymunk.Body(3.0, 7.0)
        space.add(body)
        ptr = body._body
        lib.cpBodySetPosition(ptr, (1.25, -2.5))
        lib.cpBodySetVelocity(ptr, (3.75, -4.125))
        lib.cpBodySetAngle(ptr, 0.625)
        lib.cpBodySetAngularVelocity(ptr, -0.875)
        lib.cpBodySetForce(ptr, (11.5, -12.25))
        lib.cpBodySetTorque(ptr, 13.375)
        view = _body_view(body, ffi)
        expected = {_P: 1.25, _P + 1: -2.5, _V: 3.75, _V + 1: -4.125, _F: 11.5,
                    _F + 1: -12.25, _A: 0.625, _W: -0.875, _T: 13.375}
        if any(view[i] != v for i, v in expected.items()):
            return False
        view[_F], view[_F + 1], view[_T] = -6.5, 7.75, -8.875
        f = lib.cpBodyGetForce(ptr)
        p = lib.cpBodyGetPosition(ptr)
        return bool(f.x == -6.5 and f.y == 7.75 and lib.cpBodyGetTorque(ptr) == -8.875
                    and p.x == 1.25 and p.y == -2.5)
    except Exception:  # any surprise: use the C functions instead
        return False


@functools.cache
def memory_access_verified() -> bool:
    """Whether this process may read and drive the body in the cpBody struct's memory:
    :func:`memory_layout_verified` on pymunk's cffi ``lib`` and ``ffi``, run once (on a
    throwaway space and body) at the first call and cached."""
    return memory_layout_verified(*chipmunk_lib())


def body_handle(
    space: pymunk.Space, body: pymunk.Body, lib: Any, ffi: Any, memory: bool
) -> ChipmunkMemoryBody | ChipmunkBody | PublicBody:
    """The fastest handle allowed: the memory view when ``memory`` (the caller verified
    the layout) and the space never sleeps, else the C functions when ``lib`` is given,
    else the public API."""
    if lib is None:
        return PublicBody(space, body)
    if memory and ffi is not None and math.isinf(space.sleep_time_threshold):
        return ChipmunkMemoryBody(space, body, lib, ffi)
    return ChipmunkBody(space, body, lib)


def open_body(
    space: pymunk.Space, body: pymunk.Body, access: BodyAccess
) -> ChipmunkMemoryBody | ChipmunkBody | PublicBody:
    """The handle for a ``body_access`` option (:data:`BODY_ACCESS`).

    ``"memory"`` gives the memory view if :func:`memory_access_verified` and the space
    never sleeps, else falls back to the C functions; ``"functions"`` gives the C
    functions; either falls back to the public API if pymunk's cffi ``lib`` lacks them.
    ``"api"`` gives the public API. The handle's ``kind`` says which one it is.
    """
    if access == "api":
        return PublicBody(space, body)
    lib, ffi = chipmunk_lib()
    memory = access == "memory" and lib is not None and memory_access_verified()
    return body_handle(space, body, lib, ffi, memory)
