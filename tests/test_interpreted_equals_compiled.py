"""The readable form of the closed loop is the compiled one: every stack's log, run with
numba off (``NUMBA_DISABLE_JIT=1``, a subprocess, so every kernel runs as the Python it
is written in), equals the compiled run's (to 1e-9; here, to the bit). The Wong-Reece
plant's kernel is run too.

The one kernel body serves both forms, but Python and numba do not type everything
alike. The allocator's hot start once counted a side's free wheels as ``(s1 == 0) +
(s2 == 0)``: compiled an int, interpreted the sum of two numpy bools, True + True =
True. Interpreted, ``model-based/qp`` then asked for twice the forces from its second
step on, and the mutation tool (which runs numba off) tested that other loop. This test
runs the whole loop both ways.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

#: (scenario, stack): every stack on the paper's bend, and the Wong-Reece plant's kernel.
BEND_STACKS = ("baseline", "model-based/pinv", "model-based/qp", "model-based/qp-exact",
               "adaptive/qp", "predictive/qp")
CASES = (*(("paper-right-bend", stack) for stack in BEND_STACKS),
         ("paper-right-bend-wong-reece", "model-based/qp"))
DURATION_S = 1.5  # the ramp and the bend's approach: the hot start, the estimator, the MPC

SCRIPT = """
import json, sys
from planar_sim.runner import run_scenario
from planar_sim.scenario import load_scenario
out = {}
for case in sys.argv[2:]:
    scenario, stack = case.split(":")
    r = run_scenario(load_scenario(scenario, [f"duration_s={sys.argv[1]}"]), stack)
    out[case] = {c: r[c].tolist() for c in r.columns if not c.endswith("_time_s")}
json.dump(out, sys.stdout)
"""
NAMES = tuple(f"{scenario}:{stack}" for scenario, stack in CASES)


def _logs(disable_jit: bool) -> dict[str, dict[str, list[float]]]:
    env = dict(os.environ)
    env.pop("NUMBA_DISABLE_JIT", None)
    if disable_jit:
        env["NUMBA_DISABLE_JIT"] = "1"
    out = subprocess.run([sys.executable, "-c", SCRIPT, str(DURATION_S), *NAMES], env=env,
                         capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout)  # type: ignore[no-any-return]


@pytest.mark.skipif(bool(os.environ.get("NUMBA_DISABLE_JIT")),
                    reason="compares against the compiled run")
def test_every_stack_logs_the_same_interpreted_as_compiled() -> None:
    """Six stacks on the paper's bend and ``model-based/qp`` on the Wong-Reece plant."""
    compiled, interpreted = _logs(False), _logs(True)
    assert set(compiled) == set(interpreted) == set(NAMES)
    for case in NAMES:
        a, b = compiled[case], interpreted[case]
        assert a.keys() == b.keys(), case
        for column in a:
            x, y = np.array(a[column], dtype=float), np.array(b[column], dtype=float)
            assert x.shape == y.shape, (case, column)
            # 1e-9, not 0: they agree to the bit here, but a machine whose libm rounds
            # one call otherwise must not fail the test (the predictive loop amplifies).
            np.testing.assert_allclose(y, x, rtol=1e-9, atol=1e-9, equal_nan=True,
                                       err_msg=f"{case}: {column}")
