"""CI regression on tracking error: every golden (scenario, stack) re-run and compared.

Tolerances are stated in planar_sim.regression.TOLERANCES; `qprover regress --update`
rewrites the golden file after an intended change.
"""

from __future__ import annotations

import copy
import json

import pytest

from planar_sim import regression

GOLDEN = regression.DEFAULT_GOLDEN  # shipped with the package: planar_sim/regression_golden.json


@pytest.fixture(scope="module")
def golden() -> dict:
    return json.loads(GOLDEN.read_text())


def test_golden_covers_every_case(golden: dict) -> None:
    for name, stacks in regression.CASES:
        assert name in golden, f"{name} missing from {GOLDEN}: run `qprover regress --update`"
        for stack in stacks:
            assert stack in golden[name], f"{name}/{stack} missing: run `qprover regress --update`"


@pytest.mark.parametrize(("name", "stacks"), regression.CASES, ids=[c[0] for c in regression.CASES])
def test_no_tracking_regression(golden: dict, name: str, stacks: tuple[str, ...]) -> None:
    now = regression.compute([(name, stacks)])
    findings = regression.compare({name: golden[name]}, now)
    assert not findings, "\n".join(str(f) for f in findings)


def test_compare_detects_worsening_and_flips(golden: dict) -> None:
    g = {"paper-right-bend": copy.deepcopy(golden["paper-right-bend"])}
    now = copy.deepcopy(g)
    qp = now["paper-right-bend"]["model-based/qp"]
    assert qp["stable"], "the paper's claim: the model-based QP stack is stable"
    qp["rms_cross_track_m"] *= 1.2  # 20 % worse: beyond 5 % + 5 mm
    assert [f.metric for f in regression.compare(g, now)] == ["rms_cross_track_m"]
    now = copy.deepcopy(g)
    now["paper-right-bend"]["model-based/qp"]["rms_cross_track_m"] *= 0.5  # better: passes
    assert regression.compare(g, now) == []
    now["paper-right-bend"]["model-based/qp"]["stable"] = False
    assert [f.metric for f in regression.compare(g, now)] == ["stable"]
    del now["paper-right-bend"]["model-based/qp"]
    assert [f.metric for f in regression.compare(g, now)] == ["(case)"]


def test_moved_lists_what_changed_either_way_but_not_noise(golden: dict) -> None:
    g = {"paper-right-bend": copy.deepcopy(golden["paper-right-bend"])}
    assert regression.moved(g, copy.deepcopy(g)) == []
    now = copy.deepcopy(g)
    qp = now["paper-right-bend"]["model-based/qp"]
    qp["energy_J"] *= 1.10                 # a context metric, no tolerance
    qp["rms_cross_track_m"] *= 0.5         # an improvement
    qp["max_cross_track_m"] *= 1 + 1e-9    # floating-point noise
    qp["stable"] = not qp["stable"]        # a verdict: compare's business
    got = {(f.stack, f.metric): (f.golden, f.now) for f in regression.moved(g, now)}
    assert set(got) == {("model-based/qp", "energy_J"), ("model-based/qp", "rms_cross_track_m")}
    old = g["paper-right-bend"]["model-based/qp"]["energy_J"]
    assert got[("model-based/qp", "energy_J")] == (old, old * 1.10)
    assert all(f.allowed is None for f in regression.moved(g, now))
    del now["paper-right-bend"]["model-based/qp"]   # missing: compare's business
    assert all(f.stack != "model-based/qp" for f in regression.moved(g, now))
