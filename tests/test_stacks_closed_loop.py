"""Closed loop on the planar simulator: the model-based stack follows a straight line at
1 m/s with a cross-track error under 1 cm after settling (issue 4, test 6), and, as a
regression, the paper's bend at the default gains."""

from __future__ import annotations

import numpy as np
import pytest

from qprover import control, trajectory
from qprover.terramechanics import Soil
from qprover.vehicle import VehicleParams

simulator = pytest.importorskip(
    "planar_sim.simulator", reason="planar_sim.Simulator (the plant) is not available"
)

V = VehicleParams.paper()
SOIL = Soil.paper_dry_sand()
DT = 1e-3


def closed_loop(stack, ref, T, **reset):
    sim = simulator.Simulator(V, SOIL, dt=DT)
    sim.reset(**reset)
    c = control.get(stack, V, SOIL, ref)
    c.reset()
    n = round(T / DT)
    d = np.empty(n)
    v = np.empty(n)
    rim = np.empty(n)
    for k in range(n):
        m = sim.measure()
        sim.step(c.step(k * DT, m))
        d[k] = c.tracking.d
        v[k] = m.vx
        rim[k] = V.radius * float(np.max(np.abs(m.wheel_speeds)))
    return c, d, v, rim


@pytest.mark.parametrize("stack", ["model-based/pinv", "model-based/qp-exact"])
def test_model_based_stack_follows_a_straight_line_within_1_cm(stack):
    if stack not in control.available():
        pytest.skip(f"{stack} is not registered")
    ref = trajectory.get("straight", cruise_speed=1.0, accel=1.0, length=30.0)
    # Start at rest 5 cm to the left of the line: the controller has to bring it back.
    c, d, v, _ = closed_loop(stack, ref, 12.0, y=0.05)
    settled = slice(round(6.0 / DT), None)
    assert d[0] == pytest.approx(0.05)
    assert np.max(np.abs(d[settled])) < 0.01  # cross-track error under 1 cm
    assert np.max(np.abs(v[round(8.0 / DT):] - 1.0)) < 0.01  # and at the reference speed
    assert c.fallback_count == 0


def test_paper_bend_at_the_default_gains():
    """At the default gains the paper's claim holds on this simulator: the baseline's
    wheels run away in the bend, the model-based stack (Eq. 19) recovers the path.
    A regression guard on the defaults, not a proof of the claim (docs/theory.md: it is
    gain-dependent; docs/control.md reports a neighbourhood of gains)."""
    _, d_mb, _, rim_mb = closed_loop("model-based/pinv", trajectory.RightBend.paper(), 12.0)
    _, _, _, rim_bl = closed_loop("baseline", trajectory.RightBend.paper(), 12.0)
    assert rim_bl.max() > 30.0  # runaway: rim speeds of tens of m/s
    assert rim_mb.max() < 30.0
    assert np.max(np.abs(d_mb)) < 1.0  # poor but bounded tracking
    assert abs(d_mb[-1]) < 0.05  # and back on the path
