"""The optional low-speed allocator of the model-based stack (stall recovery)."""

from __future__ import annotations

import numpy as np
import pytest

from qprover import control
from qprover.control.period import FUSED_PERIOD
from qprover.measurement import Measurement
from qprover.terramechanics import Soil
from qprover.trajectory import RightBend
from qprover.vehicle import VehicleParams


def _meas(t: float, vx: float) -> Measurement:
    w = vx / 0.1
    return Measurement(t=t, x=0.5 * t * t, y=0.0, psi=0.0, vx=vx, vy=0.0, yaw_rate=0.0,
                       wheel_speeds=np.array([w, w, w, w]))


def _counting(alloc):  # type: ignore[no-untyped-def]
    """Count the requests the allocator answers, by any path: the stacks ask the cell
    allocators' cells through allocate_into or the fused period (each cell answer is
    counted by count_cell_answer), and the rest through _without_cells (one count
    each)."""
    calls = {"n": 0}

    def spy(real):  # type: ignore[no-untyped-def]
        def counted(*args):  # type: ignore[no-untyped-def]
            calls["n"] += 1
            return real(*args)
        return counted

    if hasattr(alloc, "count_cell_answer"):
        alloc.count_cell_answer = spy(alloc.count_cell_answer)
        alloc._without_cells = spy(alloc._without_cells)
    else:
        alloc.allocate = spy(alloc.allocate)
    return calls


@pytest.mark.parametrize("fused", [True, False])
def test_low_speed_allocator_used_only_when_stalled(fused: bool) -> None:
    v = VehicleParams.paper()
    stack = control.get("model-based/qp-exact", v, Soil.paper_dry_sand(), RightBend.paper(),
                        low_speed_allocator_options={"weights": (3.0, 1.0 / v.b)})
    stack.fused_period = fused  # type: ignore[attr-defined]
    assert stack.low_speed_allocator is not None  # type: ignore[attr-defined]
    slow = _counting(stack.low_speed_allocator)  # type: ignore[attr-defined]
    normal = _counting(stack.allocator)  # type: ignore[attr-defined]
    stack.reset()
    stack.step(0.0, _meas(0.0, 0.0))  # reference at rest: the normal allocator
    assert (normal["n"], slow["n"]) == (1, 0)
    stack.step(1.0, _meas(1.0, 0.0))  # reference at 1 m/s, rover stopped: the other one
    assert (normal["n"], slow["n"]) == (1, 1)
    stack.step(1.001, _meas(1.001, 1.0))  # rolling again: back to the normal one
    assert (normal["n"], slow["n"]) == (2, 1)
    assert stack.fused_periods == (2 if fused and FUSED_PERIOD else 0)  # type: ignore[attr-defined]


def test_low_speed_option_validated() -> None:
    with pytest.raises(ValueError, match="low_speed"):
        control.get("model-based/qp-exact", low_speed=0.0)
    stack = control.get("model-based/pinv")
    assert stack.low_speed_allocator is None  # type: ignore[attr-defined]
