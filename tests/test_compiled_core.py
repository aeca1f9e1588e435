"""The compiled core: each numba kernel equals its interpreted form, and the plant's
Chipmunk handle equals pymunk's public API, bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import planar_sim.simulator as simulator_module
from planar_sim import Simulator
from planar_sim.terrain import Rectangle, SoilPatch, Terrain
from planar_sim.wheel_kernel import advance_wheels
from qprover.terramechanics import ContactModel, Soil, get_preset
from qprover.vehicle import VehicleParams

VEH = VehicleParams.paper()
SAND = Soil.paper_dry_sand()

finite = st.floats(-5.0, 5.0, allow_nan=False)


def _wheel_inputs(vx: float, spin: float, dl: float, law: float) -> tuple:
    sim = Simulator(VEH, SAND)
    ws = sim._wheels
    cm = ContactModel(SAND, VEH.wheel)
    for i in range(4):
        ws.set_constants(i, ws.constants(cm.patch(VEH.normal_load * (0.5 + 0.25 * i))))
    prm = ws.prm.copy()
    prm[5] = law
    st_ = np.zeros((5, 4))
    st_[0] = [spin, -spin, 0.5 * spin, 2.0 * spin]
    st_[1] = [dl, -dl, 0.0, 0.5 * dl]
    return ws.consts.copy(), ws.geo.copy(), prm, st_


@settings(max_examples=200, deadline=None)
@given(vx=finite, vy=finite, r=finite, spin=st.floats(-60.0, 60.0), dl=st.floats(-0.02, 0.02),
       torque=st.floats(-3.0, 3.0), law=st.sampled_from([0.0, 1.0, 2.0]))
def test_wheel_kernel_equals_its_interpreted_form(
    vx: float, vy: float, r: float, spin: float, dl: float, torque: float, law: float
) -> None:
    consts, geo, prm, st_ = _wheel_inputs(vx, spin, dl, law)
    gam = (torque, -torque, 0.5 * torque, 0.0)
    out_c, out_p = np.zeros((5, 4)), np.zeros((5, 4))
    res_c = advance_wheels(consts, geo, prm, vx, vy, r, gam, st_, out_c)
    res_p = advance_wheels.py_func(consts, geo, prm, vx, vy, r, gam, st_, out_p)
    assert res_c[3] == res_p[3]
    np.testing.assert_allclose(res_c[:3], res_p[:3], rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(out_c, out_p, rtol=1e-13, atol=1e-15)


def test_wheel_kernel_flags_the_first_runaway_wheel() -> None:
    consts, geo, prm, st_ = _wheel_inputs(0.0, 0.0, 0.0, 0.0)
    st_[0] = [0.0, 2e3, math.nan, 0.0]  # rim speed 200 m/s on wheel 2, NaN on wheel 3
    _, _, _, bad = advance_wheels(consts, geo, prm, 0.0, 0.0, 0.0, (0.0,) * 4, st_,
                                  np.zeros((5, 4)))
    assert bad == 1


def _trajectory(terrain: object, **kw: object) -> np.ndarray:
    sim = Simulator(VEH, terrain, **kw)  # type: ignore[arg-type]
    sim.reset(vx=0.3, yaw_rate=0.2, wheel_speeds=(4.0, 3.0, 6.0, 7.0))
    rows = []
    for k in range(1500):
        g = 1.5 * math.sin(1e-2 * k)
        sim.step((g, g, -0.5 * g, 2.0 - g))
        rows.append(sim.log_values())
    return np.array(rows)


@pytest.mark.parametrize(
    "kw",
    [{}, {"load_transfer": True}, {"substeps": 3}, {"lateral_relaxation": "ground"}],
    ids=["default", "load-transfer", "substeps", "ground-relaxation"],
)
def test_chipmunk_handle_equals_the_public_pymunk_api(
    kw: dict, monkeypatch: pytest.MonkeyPatch
) -> None:
    terrain = Terrain(SAND, [SoilPatch(Rectangle(0.1, -5.0, 10.0, 5.0), get_preset("lete-sand"))])
    fast = _trajectory(terrain, **kw)
    monkeypatch.setattr(simulator_module, "CHIPMUNK_LIB", None)
    public = _trajectory(terrain, **kw)
    assert isinstance(Simulator(VEH, SAND)._cp, simulator_module._PublicBody)
    np.testing.assert_array_equal(fast, public)
    assert np.ptp(fast[:, 0]) > 0.3  # it moved (through the patch)
