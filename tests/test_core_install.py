"""The light core install: ``pip install .`` into a fresh venv gives the controller alone.

The venv gets the core dependencies only (numpy, scipy, osqp, numba; no extra), runs one
``model-based/qp`` stack step through qprover's public API, and has none of the extras'
packages. The project is copied to a temporary folder first, so that the build (pip
builds a local project in its tree) leaves nothing in the working tree.

It installs from the package index (or pip's configured ``--find-links`` and cache), so
it takes about a minute with a warm pip cache; it is marked ``slow`` and runs in
``make test`` (CI). Set ``QPROVER_SKIP_INSTALL_TEST=1`` to skip it offline.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ABSENT = ("dask", "distributed", "pyarrow", "matplotlib", "typer", "pymunk", "cvxpy",
          "pandas", "rich", "pydantic", "qpsolvers", "control")

STEP = textwrap.dedent("""
    import importlib.util, json
    import numpy as np
    import qprover
    from qprover import control, trajectory
    from qprover.measurement import Measurement
    from qprover.terramechanics import Soil
    from qprover.vehicle import VehicleParams

    ctrl = control.get("model-based/qp", VehicleParams.paper(), Soil.paper_dry_sand(),
                       trajectory.get("straight", cruise_speed=1.0))
    m = Measurement(t=0.5, x=0.0, y=0.0, psi=0.0, vx=1.0, vy=0.0, yaw_rate=0.0,
                    wheel_speeds=np.array([10.5, 10.4, 10.6, 10.3]))
    tq = ctrl.step(0.5, m)
    assert tq.shape == (4,) and np.all(np.isfinite(tq)), tq
    present = [n for n in json.loads(__import__("sys").argv[1])
               if importlib.util.find_spec(n) is not None]
    errors = {}
    for mod in ("planar_sim", "qprover.slip_loop"):
        try:
            __import__(mod)
        except ImportError as exc:
            errors[mod] = str(exc)
    print(json.dumps({"torques": tq.tolist(), "present": present, "errors": errors,
                      "version": qprover.__version__ if hasattr(qprover, "__version__")
                      else None}))
""")


def _copy_project(dst: Path) -> Path:
    dst.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", ".venv", "build", "dist")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, dst / name)
    for d in ("src", "planar_sim", "analysis"):
        shutil.copytree(ROOT / d, dst / d, ignore=ignore)
    for extra in ("LICENSE",):
        if (ROOT / extra).exists():
            shutil.copy2(ROOT / extra, dst / extra)
    return dst


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("QPROVER_SKIP_INSTALL_TEST") == "1",
                    reason="QPROVER_SKIP_INSTALL_TEST=1")
def test_core_install_runs_a_qp_step_without_the_extras(tmp_path: Path) -> None:
    import json

    t0 = time.perf_counter()
    src = _copy_project(tmp_path / "project")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    res = subprocess.run([str(py), "-m", "pip", "install", "--quiet", str(src)],
                         capture_output=True, text=True, env=env, timeout=1200)
    assert res.returncode == 0, res.stdout + res.stderr
    res = subprocess.run([str(py), "-c", STEP, json.dumps(ABSENT)], capture_output=True,
                         text=True, env=env, cwd=tmp_path, timeout=600)
    assert res.returncode == 0, res.stdout + res.stderr
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert len(out["torques"]) == 4
    assert out["present"] == [], f"the core install pulled in {out['present']}"
    # a missing extra names the extra to install
    assert 'pip install "qprover[sim]"' in out["errors"]["planar_sim"]
    assert 'pip install "qprover[slip-loop]"' in out["errors"]["qprover.slip_loop"]
    print(f"fresh core venv: {time.perf_counter() - t0:.0f} s")
