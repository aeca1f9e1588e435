"""The regression's judgement (planar_sim.regression) on hand-made golden and new
metrics: the tolerance rows of its docstring, a worsening at and beyond its allowance, a
flipped verdict, an unstable case's divergence slack, the numbers that moved, the cases
missing on either side. No run: the closed loops are the golden file's concern
(``qprover regress``)."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest

from planar_sim import regression
from planar_sim.regression import (
    DIVERGENCE_SLACK_S,
    MOVED_RTOL,
    STORED,
    TOLERANCES,
    Finding,
    compare,
    missing_cases,
    moved,
    tolerance,
)

#: The module docstring's table, typed from it: metric -> (abs, rel).
DOCUMENTED = {
    "rms_cross_track_m": (0.005, 0.05),
    "max_cross_track_m": (0.01, 0.05),
    "rms_heading_error_rad": (0.005, 0.05),
    "max_heading_error_rad": (0.01, 0.05),
    "final_position_error_m": (0.02, 0.05),
}


def _metrics(**over: Any) -> dict[str, Any]:
    m: dict[str, Any] = {"rms_cross_track_m": 0.02, "max_cross_track_m": 0.08,
                         "rms_heading_error_rad": 0.03, "max_heading_error_rad": 0.1,
                         "final_position_error_m": 0.2, "stable": True, "diverged_at_s": None,
                         "recovered": True, "slip_saturated_fraction": 0.1, "energy_J": 50.0}
    m.update(over)
    return m


def _one(**over: Any) -> dict[str, dict[str, dict[str, Any]]]:
    return {"straight": {"baseline": _metrics(**over)}}


def test_the_tolerances_are_the_documented_ones() -> None:
    assert TOLERANCES == DOCUMENTED
    assert DIVERGENCE_SLACK_S == 0.25 and MOVED_RTOL == 1e-6
    assert set(STORED) == {*DOCUMENTED, "stable", "diverged_at_s", "recovered",
                           "slip_saturated_fraction", "energy_J"}
    for metric, (a, r) in DOCUMENTED.items():
        assert tolerance(metric, 0.4) == pytest.approx(a + r * 0.4, rel=1e-15)
        assert tolerance(metric, -0.4) == pytest.approx(a + r * 0.4, rel=1e-15)


@pytest.mark.parametrize("metric", sorted(DOCUMENTED))
def test_a_metric_may_worsen_up_to_its_allowance(metric: str) -> None:
    """At ``golden + abs + rel golden``: no finding; a hair above: one, naming the metric,
    both values and the allowance; any improvement: none."""
    golden = _one()
    g = golden["straight"]["baseline"][metric]
    allowed = g + tolerance(metric, g)
    assert compare(golden, _one(**{metric: allowed})) == []
    assert compare(golden, _one(**{metric: 0.0})) == []
    worse = allowed * (1 + 1e-9)
    (f,) = compare(golden, _one(**{metric: worse}))
    assert (f.scenario, f.stack, f.metric, f.golden, f.now) == ("straight", "baseline",
                                                                metric, g, worse)
    assert f.allowed == pytest.approx(allowed, rel=1e-15)
    assert str(f) == (f"straight / baseline: {metric} worsened from {g:.5g} to {worse:.5g} "
                      f"(allowed up to {allowed:.5g})")


def test_every_metric_beyond_its_allowance_is_a_finding() -> None:
    now = _one(**{m: 10.0 for m in DOCUMENTED})
    assert [f.metric for f in compare(_one(), now)] == list(TOLERANCES)


@pytest.mark.parametrize(("was", "now"), [(True, False), (False, True)])
def test_a_flipped_verdict_is_one_finding_and_hides_the_metrics(was: bool, now: bool) -> None:
    golden = _one(stable=was, diverged_at_s=None if was else 4.0)
    new = _one(stable=now, diverged_at_s=None if now else 4.0, rms_cross_track_m=9.0)
    (f,) = compare(golden, new)
    assert (f.metric, f.golden, f.now, f.allowed) == ("stable", was, now, None)
    assert str(f) == f"straight / baseline: stable was {was}, now {now}"


def test_an_unstable_case_is_judged_on_when_it_fails() -> None:
    """It may fail up to DIVERGENCE_SLACK_S earlier, or later; its tracking metrics are
    not compared (they describe a diverged path)."""
    golden = _one(stable=False, diverged_at_s=4.0)
    at_slack = _one(stable=False, diverged_at_s=4.0 - DIVERGENCE_SLACK_S,
                    rms_cross_track_m=9.0, max_cross_track_m=9.0)
    assert compare(golden, at_slack) == []
    assert compare(golden, _one(stable=False, diverged_at_s=6.0)) == []
    early = 4.0 - DIVERGENCE_SLACK_S - 0.01
    (f,) = compare(golden, _one(stable=False, diverged_at_s=early))
    assert (f.metric, f.golden, f.now, f.allowed) == ("diverged_at_s", 4.0, early, None)
    # a failure with no time on either side (a verdict from the end of the run) passes
    assert compare(golden, _one(stable=False, diverged_at_s=None)) == []
    assert compare(_one(stable=False), _one(stable=False, diverged_at_s=0.0)) == []


def test_a_case_missing_from_the_new_run_is_a_finding() -> None:
    golden = {"straight": {"baseline": _metrics(), "model-based/qp": _metrics()}}
    (f,) = compare(golden, _one())
    assert (f.stack, f.metric, f.golden, f.now) == ("model-based/qp", "(case)", "present",
                                                    "missing")
    assert compare(golden, {}) == [
        Finding("straight", s, "(case)", "present", "missing", None)
        for s in ("baseline", "model-based/qp")]
    # a case only the new run has is not the golden file's: not judged
    assert compare(_one(), {**golden, "circle": {"baseline": _metrics()}}) == []


def test_moved_lists_every_stored_number_beyond_its_relative_change() -> None:
    """Either direction, any stored number (energy_J has no tolerance); bools and None
    are left out, and so are changes within MOVED_RTOL or 1e-12 absolute."""
    golden = _one(diverged_at_s=None)
    same = copy.deepcopy(golden)
    same["straight"]["baseline"]["energy_J"] *= 1 + 0.5 * MOVED_RTOL
    assert moved(golden, same) == []
    now = _one(energy_J=50.0 * (1 + 3 * MOVED_RTOL), rms_cross_track_m=0.019,
               stable=False, recovered=False, diverged_at_s=3.0)
    found = {(f.metric, f.golden, f.now, f.allowed) for f in moved(golden, now)}
    assert found == {("energy_J", 50.0, 50.0 * (1 + 3 * MOVED_RTOL), None),
                     ("rms_cross_track_m", 0.02, 0.019, None)}
    tiny = _one(slip_saturated_fraction=0.0)
    assert moved(tiny, _one(slip_saturated_fraction=1e-12)) == []  # at the floor: kept
    assert [f.metric for f in moved(tiny, _one(slip_saturated_fraction=1.2e-12))] == [
        "slip_saturated_fraction"]
    # at the relative bound exactly (a power of two, so the tie is exact): not moved
    assert moved(_one(energy_J=1.0), _one(energy_J=1.0 - 2.0**-20), rtol=2.0**-20) == []
    # a number that changed sign moved, however small its sum
    assert [f.metric for f in moved(_one(energy_J=0.5), _one(energy_J=-0.5))] == ["energy_J"]
    assert moved(golden, {}) == []  # missing cases are compare's
    assert [f.metric for f in moved(golden, now, rtol=0.1)] == []


def test_missing_cases_lists_the_cases_the_golden_file_lacks() -> None:
    cases = (("straight", ("baseline", "model-based/qp")), ("circle", ("baseline",)))
    assert missing_cases(_one(), cases) == [("straight", "model-based/qp"),
                                            ("circle", "baseline")]
    assert missing_cases({"straight": {"baseline": {}, "model-based/qp": {}},
                          "circle": {"baseline": {}}}, cases) == []


def test_check_reports_a_case_the_golden_file_lacks_and_judges_the_rest(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """check_and_moved re-runs only the golden file's cases: the missing one is a
    finding without a run, the present one is compared, and what moved is listed."""
    golden = _one()
    path = tmp_path / "golden.json"
    path.write_text(json.dumps(golden))
    ran: list[Any] = []

    def compute(cases: Any, progress: Any = None) -> Any:
        ran.append(list(cases))
        return _one(rms_cross_track_m=1.0, energy_J=60.0)

    monkeypatch.setattr(regression, "compute", compute)
    findings, drift = regression.check_and_moved(path)
    assert ran == [[("straight", ("baseline",))]]
    lacking = missing_cases(golden)  # every case of CASES but straight / baseline
    assert len(lacking) == sum(len(s) for _, s in regression.CASES) - 1
    assert [(f.scenario, f.stack, f.metric, f.golden, f.now) for f in findings] == [
        *((n, s, "(case)", "missing from the golden file", "not checked") for n, s in lacking),
        ("straight", "baseline", "rms_cross_track_m", 0.02, 1.0)]
    assert {f.metric for f in drift} == {"rms_cross_track_m", "energy_J"}
    assert regression.check(path) == findings


def test_update_rewrites_the_golden_file_with_every_case(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """update() runs CASES and writes sorted, indented JSON with a final newline, which
    load_golden reads back; the old file is replaced whole."""
    asked: list[Any] = []

    def compute(cases: Any, progress: Any = None) -> Any:
        asked.append(cases)
        return {"straight": {"model-based/qp": _metrics(), "baseline": _metrics()}}

    monkeypatch.setattr(regression, "compute", compute)
    path = tmp_path / "golden.json"
    path.write_text("stale")
    data = regression.update(path)
    assert asked == [regression.CASES]
    text = path.read_text()
    assert text == json.dumps(data, indent=2, sort_keys=True) + "\n"
    assert text.index('"baseline"') < text.index('"model-based/qp"')
    assert regression.load_golden(path) == data
