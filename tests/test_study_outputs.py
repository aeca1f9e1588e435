"""The shipped records of six studies are what their code computes today.

``docs/wong-reece.md`` and ``docs/results.md`` quote their numbers from JSON files under
``docs/figures``; a study whose code moved on while its record stayed would leave the
docs quoting numbers nothing reproduces. These tests recompute each record (the parts
that take seconds, without the figures) and compare it with the shipped file:

* ``wong_reece/wong_reece.json`` (``analysis.wong_reece_curves``): the two wheel models
  on three soils, the quadrature's convergence, Bekker's limit and Ishigami's set. Pure
  model evaluations: relative 1e-9.
* ``wong_reece/mismatch/mismatch.json`` (``analysis.wong_reece_mismatch``): a closed
  loop on the Wong-Reece plant. Relative 1e-3 (with 1e-9 absolute): the docs quote these
  numbers to three significant digits, and a closed loop's last digits may move with a
  change that leaves every golden case in place.
* ``sensitivity/summary.json`` and ``low-speed/summary.json`` (``analysis.sensitivity``,
  every study of it: 48 gain sets and their variants on the paper's bend), with the
  README's counts (the claim on 18 of 48 gain sets, the model-based stacks stable on
  33, the low-speed priority and every blend of it on 48). Counts exactly, medians at
  relative 1e-3.
* the identifiability table of ``docs/estimation.md`` (``analysis.estimation_study``):
  each singular value above the numerical noise, to the significant digits the table
  gives it.
* ``slip_loop/*.json`` (``analysis.slip_loop_study``: margins, loop-shaped gains,
  critical speeds, the margins at named points) at relative 1e-6, and the numbers
  ``docs/stability.md`` quotes from them: its tables and its named points, to the digits
  it gives.
* ``predictive/envelope.json`` and ``bend_pace.json`` (``analysis.envelope``): the
  offline optimum of the paper's bend, and the map points and lag budgets whose shipped
  solve took under 15 s (IPOPT; 6 of 17 and 1 of 4), at relative 1e-4.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"
FIGURES = DOCS / "figures"


def _differences(shipped: Any, now: Any, rtol: float, atol: float,
                 path: str = "") -> list[str]:
    """Where ``now`` differs from ``shipped`` (nested dicts and lists of numbers and text):
    a missing key, another length, another value, or a number beyond the tolerance."""
    if isinstance(shipped, dict):
        if not isinstance(now, dict):
            return [f"{path}: a table, now {now!r}"]
        out = [f"{path}/{k}: missing now" for k in shipped if k not in now]
        for k in shipped:
            if k in now:
                out += _differences(shipped[k], now[k], rtol, atol, f"{path}/{k}")
        return out
    if isinstance(shipped, list):
        if not isinstance(now, list) or len(now) != len(shipped):
            return [f"{path}: {len(shipped)} values, now {now!r:.80}"]
        return [d for i, (a, b) in enumerate(zip(shipped, now, strict=True))
                for d in _differences(a, b, rtol, atol, f"{path}[{i}]")]
    if isinstance(shipped, float) and isinstance(now, int | float) \
            and not isinstance(now, bool):
        ok = math.isclose(shipped, now, rel_tol=rtol, abs_tol=atol)
        return [] if ok else [f"{path}: {shipped!r} shipped, {now!r} now"]
    return [] if shipped == now else [f"{path}: {shipped!r} shipped, {now!r} now"]


def _as_json(value: Any) -> Any:
    """``value`` as the JSON file holds it (tuples as lists, numpy numbers as floats)."""
    return json.loads(json.dumps(value))


def test_the_difference_finder_can_fail() -> None:
    """The comparison sees a moved number, a missing key and another length."""
    shipped = {"a": 1.0, "b": [1.0, 2.0], "c": {"d": "x"}}
    assert _differences(shipped, _as_json(shipped), 1e-9, 0.0) == []
    assert _differences(shipped, {"a": 1.0 + 1e-6, "b": [1.0, 2.0], "c": {"d": "x"}},
                        1e-9, 0.0) == ["/a: 1.0 shipped, 1.000001 now"]
    assert _differences(shipped, {"a": 1.0, "b": [1.0], "c": {}}, 1e-9, 0.0) == [
        "/b: 2 values, now [1.0]", "/c/d: missing now"]


def test_the_wong_reece_record_is_what_the_models_give() -> None:
    from analysis import wong_reece_curves as study
    from qprover.physics import wong_reece as kernels
    from qprover.terramechanics import Wheel

    shipped = json.loads((FIGURES / "wong_reece" / "wong_reece.json").read_text())
    wheel = Wheel.paper()
    assert shipped["wheel"] == {"radius": wheel.radius, "width": wheel.width}
    assert shipped["Fn"] == study.FN
    assert shipped["nodes_per_interval"] == kernels.WR_NODES
    assert shipped["map_power"] == kernels.WR_MAP_POWER
    slips = np.asarray(shipped["curves"]["paper-dry-sand"]["s"])
    data = study.compare_models(wheel, slips)
    now = {
        "soils": {n: {k: v for k, v in d.items() if k != "curves"} for n, d in data.items()},
        "curves": {n: d["curves"] for n, d in data.items()},
        "convergence": study.convergence(wheel),
        "bekker_limit": study.bekker_limit(wheel),
        "ishigami_2007_parameters": study.ishigami_curve(),
    }
    assert list(now["soils"]) == list(shipped["soils"])
    diffs = _differences({k: shipped[k] for k in now}, _as_json(now), 1e-9, 1e-12)
    assert diffs == [], diffs[:10]


@pytest.mark.slow
def test_the_mismatch_record_is_what_the_closed_loop_gives() -> None:
    from analysis import wong_reece_mismatch as study

    shipped = json.loads((FIGURES / "wong_reece" / "mismatch" / "mismatch.json").read_text())
    data = study.mismatch(shipped["scenario"], shipped["stack"])
    now = _as_json({k: v for k, v in data.items() if not k.startswith("_")})
    assert now["samples"] == shipped["samples"] and now["stable"] == shipped["stable"]
    diffs = _differences(shipped, now, 1e-3, 1e-9)
    assert diffs == [], diffs[:10]


def _significant(text: str) -> int:
    """The significant digits of a number as written (``9.7e-2``: 2, ``0.15``: 2,
    ``1``: 1)."""
    mantissa = text.lower().lstrip("+-").split("e")[0].replace(".", "").lstrip("0")
    return max(len(mantissa), 1)


def _as_written(value: float, text: str) -> bool:
    """Whether ``value`` rounds to ``text`` at the digits ``text`` has."""
    return float(f"{value:.{_significant(text)}g}") == float(text)


def test_rounding_to_the_digits_written() -> None:
    assert _significant("9.7e-2") == 2 and _significant("0.15") == 2
    assert _significant("1") == 1 and _significant("7e-2") == 1
    assert _significant("-2.14") == 3 and _significant("0.097") == 2
    assert _as_written(0.0974, "9.7e-2") and not _as_written(0.0976, "9.7e-2")
    assert _as_written(0.074, "7e-2") and not _as_written(0.076, "7e-2")


def test_the_identifiability_table_is_what_the_study_computes() -> None:
    from analysis.estimation_study import EXCITATIONS, identifiability
    from qprover.terramechanics import get_preset

    text = (DOCS / "estimation.md").read_text(encoding="utf-8")
    head = text.index("| excitation | paper's sand | LETE sand | rank |")
    rows = [line for line in text[head:].splitlines()[2:2 + len(EXCITATIONS)]]
    assert len(rows) == len(EXCITATIONS) and all(r.startswith("| ") for r in rows), rows
    computed = {name: identifiability(get_preset(name))
                for name in ("paper-dry-sand", "lete-sand")}
    checked = 0
    for k, row in enumerate(rows):
        cells = [c.strip() for c in row.strip("|").split("|")]
        for column, name in ((1, "paper-dry-sand"), (2, "lete-sand")):
            label, sv, _rank = computed[name][k]
            written = re.findall(r"\d[\d.]*(?:e-?\d+)?", cells[column].replace("*", ""))
            for i, w in enumerate(written):
                if float(w) < 1e-9:  # numerical noise: the table gives its order only
                    assert sv[i] < 1e-9, (label, name, i, sv[i])
                    continue
                assert _as_written(sv[i], w), (label, name, i, sv[i], w)
                checked += 1
    assert checked >= 24


@pytest.mark.slow
def test_the_sensitivity_records_and_the_readmes_counts(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    from analysis import sensitivity

    def by_row(summary: dict[str, Any]) -> dict[str, Any]:
        """A study's rows keyed by (label, stack): their order is not part of the record."""
        return {study: {f"{r['label']} | {r['stack']}": r for r in rows}
                if isinstance(rows, list) else rows for study, rows in summary.items()}

    sensitivity.main(tmp_path, jobs=2)
    capsys.readouterr()
    now = json.loads((tmp_path / "summary.json").read_text())
    for record in ("sensitivity", "low-speed"):
        shipped = json.loads((FIGURES / record / "summary.json").read_text())
        diffs = _differences(by_row(shipped), by_row(now), 1e-3, 1e-9)
        assert diffs == [], (record, diffs[:10])
    claim = {r["stack"]: r for r in now["claim"]}
    assert now["claim_holds_on"] == {"gain_sets": 48, "holds": 18, "baseline_unstable": 32}
    assert claim["model-based/pinv"]["stable"] == claim["model-based/qp"]["stable"] == 33
    priority = {r["label"]: r["stable"] for r in now["low-speed-priority"]}
    assert priority == {"off": 33, "force priority below 0.15 m/s": 36,
                        "force priority below 0.3 m/s": 48}
    assert [r["stable"] for r in now["recovery-blend"]] == [48] * 5


def test_the_critical_speed_table_is_what_the_study_computes() -> None:
    """``docs/stability.md``'s critical speeds are the study's ``critical_speeds.json``
    rows, to the digits the table gives: a row for ``s0`` from -0.9 to 0 gives one value
    for the three slips, or the range from the first to the last."""
    from qprover.slip_loop import SlipLoopStudy, paper_gain_sets
    from qprover.terramechanics import Soil
    from qprover.vehicle import VehicleParams

    study = SlipLoopStudy(maps={}, designs={}, soil_name="paper-dry-sand", rate_hz=1000.0,
                          gain_sets=paper_gain_sets(), vehicle=VehicleParams.paper(),
                          soil=Soil.paper_dry_sand())
    rec = {(r["gain_set"], r["sampling"], r["s0"]): r["critical_speed_mps"]
           for r in study.critical_speeds_record()["rows"]}
    text = (DOCS / "stability.md").read_text(encoding="utf-8")
    head = text.index("| $s_0$ | Table I, c2d forward | Table I, Padé 3 |")
    rows = text[head:].splitlines()[2:6]
    columns = [("table-i", "c2d forward"), ("table-i", "pade 3"), ("fig10", "c2d forward"),
               ("fig10", "pade 3")]
    slips = {0: (-0.9, -0.5, 0.0), 1: (0.3,), 2: (0.6,), 3: (0.8,)}
    checked = 0
    for k, row in enumerate(rows):
        cells = [c.strip() for c in row.strip("|").split("|")][1:]
        assert len(cells) == 4, row
        for (gains, sampling), cell in zip(columns, cells, strict=True):
            values = [rec[(gains, sampling, s)] for s in slips[k]]
            written = cell.split(" to ")
            if len(written) == 2:  # the range over the braking slips, first to last
                pairs = [(values[0], written[0]), (values[-1], written[1])]
            else:
                pairs = [(v, written[0]) for v in values]
            for value, w in pairs:
                assert value is not None and _as_written(value, w), (gains, sampling, k, value, w)
                checked += 1
    assert checked == 22  # 3 + 2 + 3 + 2 on the braking row, 4 on each other


def test_critical_speed_says_when_there_is_no_change_in_its_bracket() -> None:
    from qprover.errors import ParameterError
    from qprover.slip_loop import PIGains, SampleHold, critical_speed
    from qprover.terramechanics import Soil
    from qprover.vehicle import VehicleParams

    v, s, g = VehicleParams.paper(), Soil.paper_dry_sand(), PIGains.table_i()
    implicit = SampleHold.at_rate(1000.0, method="c2d", discretisation="implicit")
    assert critical_speed(v, s, 0.0, g, implicit) is None  # stable down to 0.01 m/s
    forward = SampleHold.at_rate(1000.0, method="c2d", discretisation="forward")
    assert critical_speed(v, s, 0.0, g, forward, hi=1.0) is None  # unstable up to 1 m/s
    c = critical_speed(v, s, 0.0, g, forward, tol=1e-3)
    assert c is not None and 1.4537 - 1e-3 <= c <= 1.4537 + 1e-3
    with pytest.raises(ParameterError, match=r"critical_speed\.hi = 0\.005"):
        critical_speed(v, s, 0.0, g, forward, hi=0.005)


def test_the_plant_table_is_what_the_linearisation_gives() -> None:
    """``docs/stability.md``'s plant table at 1 m/s: k, p, b, b/p and Gamma_0 of
    :func:`~qprover.slip_loop.operating_point`, each to the digits the table gives."""
    from qprover.slip_loop import operating_point
    from qprover.terramechanics import Soil
    from qprover.vehicle import VehicleParams

    v, s = VehicleParams.paper(), Soil.paper_dry_sand()
    text = (DOCS / "stability.md").read_text(encoding="utf-8")
    head = text.index("| $s_0$ | $k$ [N] | $p$ [rad/s] |")
    rows = text[head:].splitlines()[2:8]
    checked = 0
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        op = operating_point(v, s, 1.0, float(cells[0]))
        b = op.ds_domega / op.J
        for value, w in zip((op.slope, op.pole, b, b / op.pole, op.torque), cells[1:],
                            strict=True):
            assert _as_written(value, w), (cells[0], value, w)
            checked += 1
    assert checked == 30


def _slip_loop_records() -> dict[str, Any]:
    """The four JSON records of the slip-loop study, computed now (no figures)."""
    from qprover.slip_loop import slip_loop_study

    study = slip_loop_study()
    return {"margins": study.margins_record(), "loopshaped": study.loopshaped_record(),
            "critical_speeds": study.critical_speeds_record(),
            "point_margins": study.point_margins_record()}


@pytest.fixture(scope="module")
def slip_loop_records() -> dict[str, Any]:
    return _slip_loop_records()


def _shipped_slip_loop(name: str) -> Any:
    return json.loads((FIGURES / "slip_loop" / f"{name}.json").read_text(encoding="utf-8"))


def test_the_slip_loop_records_are_what_the_study_computes(
        slip_loop_records: dict[str, Any]) -> None:
    """``docs/figures/slip_loop/*.json`` (``analysis.slip_loop_study``) are today's study,
    at relative 1e-6: every value the docs quote has four digits or fewer. python-control's
    gain margin at the points where it is numerically zero moves from run to run in its
    last digits; it is held below 1e-9 instead."""
    for name, now in slip_loop_records.items():
        shipped = _shipped_slip_loop(name)
        now = _as_json(now)
        if name == "point_margins":
            for a, b in zip(shipped["rows"], now["rows"], strict=True):
                gm_a, gm_b = a["python_control"].pop("gm"), b["python_control"].pop("gm")
                assert (gm_a is None) == (gm_b is None), (a, b)
                if gm_a is not None and gm_a < 1e-9:
                    assert gm_b < 1e-9, (a, b)
                elif gm_a is not None:
                    assert math.isclose(gm_a, gm_b, rel_tol=1e-6), (a, b)
        diffs = _differences(shipped, now, 1e-6, 1e-9)
        assert diffs == [], (name, diffs[:10])


#: A number as the docs write it: digits, with or without decimals (a regex group).
N = r"(\d+(?:\.\d+)?)"


def _quoted(pattern: str, text: str) -> list[str]:
    """The groups of the one match of ``pattern`` in ``text`` (commas dropped)."""
    found = re.findall(pattern, text)
    assert len(found) == 1, (pattern, found)
    groups = found[0] if isinstance(found[0], tuple) else (found[0],)
    return [g.replace(",", "") for g in groups]


def test_stability_md_quotes_the_slip_loop_records() -> None:
    """``docs/stability.md``'s stable-point table, continuous-loop bounds and named-point
    margins are the shipped records (held to the study by the test above), to the digits
    the page gives."""
    text = " ".join((DOCS / "stability.md").read_text(encoding="utf-8").split())
    rows = _shipped_slip_loop("margins")["rows"]

    def of(gain_set: str, sampling: str) -> list[dict[str, Any]]:
        out = [r for r in rows if r["gain_set"] == gain_set and r["sampling"] == sampling]
        assert len(out) == 152, (gain_set, sampling)
        return out

    labels = ("continuous", "c2d-forward 1000 Hz", "c2d-implicit 1000 Hz", "pade3 1000 Hz")
    for gain_set, head in (("table-i", "| Table I (300, 1000) |"),
                           ("fig10", "| Fig. 10 (100, 100) |")):
        cells = text[text.index(head) + len(head):].split("|")[:4]
        stable = [sum(r["stable"] for r in of(gain_set, s)) for s in labels]
        assert [int(c) for c in cells] == stable, (gain_set, cells, stable)
    cont = {g: of(g, "continuous") for g in ("table-i", "fig10")}
    pm = _quoted(r"phase margin is at least (\d+)° \(Table I\) and (\d+)° \(Fig\. 10\)", text)
    assert [math.floor(min(r["pm_deg"] for r in cont[g])) for g in cont] == [int(p) for p in pm]
    assert all(r["ms"] == 1.0 and r["stable"] for g in cont for r in cont[g])
    lo, hi = _quoted(r"crossover frequencies run from ([\d,]+) to ([\d,]+) rad/s", text)
    wc = [r["wc"] for r in cont["table-i"]]
    assert _as_written(min(wc), lo) and float(f"{max(wc):.2g}") == float(hi), (lo, hi)
    by_s0 = {r["s0"]: r["wc"] for r in cont["table-i"] if r["v0"] == 1.0}
    at_08, at_0 = _quoted(r"at 1 m/s is ([\d,]+) rad/s at \$s_0\$ = 0\.8 and ([\d,]+) rad/s", text)
    assert _as_written(by_s0[0.8], at_08)
    assert all(float(f"{by_s0[s]:.2g}") == float(at_0) for s in by_s0 if s <= 0.0)

    points = {(r["sampling"], r["v0"], r["s0"]): r
              for r in _shipped_slip_loop("point_margins")["rows"]}
    implicit, forward = points[("c2d implicit", 1.7, 0.3)], points[("c2d forward", 1.7, 0.3)]
    quoted = {
        "implicit": _quoted(rf"gain margin of {N} dB, a phase margin of {N}°, "
                            rf"\$\\omega_c\$ = ([\d,]+) rad/s and \$M_s\$ = {N}", text),
        "forward": _quoted(rf"The forward PI at the same point gives {N} dB, {N}°, "
                           rf"([\d,]+) rad/s and {N}", text),
    }
    for key, row in (("implicit", implicit), ("forward", forward)):
        ours = row["ours"]
        for value, w in zip((ours["gm_db"], ours["pm_deg"], ours["wc"], ours["ms"]),
                            quoted[key], strict=True):
            assert _as_written(value, w), (key, value, w)
    slow, fast = points[("c2d forward", 1.5, 0.0)], points[("c2d forward", 3.0, 0.0)]
    assert _as_written(slow["ours"]["gm"], _quoted(rf"true gain margin of {N}", text)[0])
    assert slow["python_control"]["gm"] < 1e-9 and slow["python_control"]["wg"] == 0.0
    assert _as_written(fast["ours"]["gm"], _quoted(rf"where the true value is {N}", text)[0])
    assert fast["python_control"]["gm"] is None  # `inf`
    for row in points.values():  # "Its phase margins and crossovers agree with ours"
        assert math.isclose(row["python_control"]["pm_deg"], row["ours"]["pm_deg"], abs_tol=1e-6)
        assert math.isclose(row["python_control"]["wc"], row["ours"]["wc"], rel_tol=1e-9)


#: Shipped envelope records recomputed by the test below: the paper's bend, and the
#: map points and lag budgets whose shipped solve took less than this [s] (the whole
#: record takes about 25 minutes of IPOPT).
CHEAP_SOLVE_S = 15.0


def _envelope_cases() -> list[Any]:
    pred = FIGURES / "predictive"
    envelope = json.loads((pred / "envelope.json").read_text(encoding="utf-8"))["records"]
    pace = json.loads((pred / "bend_pace.json").read_text(encoding="utf-8"))
    cases = [(f"{r['case']} v={r['cruise_speed_mps']:g} R={r['radius_m']:g}", r)
             for r in envelope if r["case"] == "paper-right-bend" or r["wall_s"] < CHEAP_SOLVE_S]
    cases += [(f"pace lag={r['lag_max_m']:g}", r) for r in pace if r["wall_s"] < CHEAP_SOLVE_S]
    return [pytest.param(name, r, id=name) for name, r in cases]


@pytest.mark.slow
@pytest.mark.parametrize(("case", "shipped"), _envelope_cases())
def test_the_envelope_records_are_what_ipopt_gives(case: str, shipped: dict[str, Any]) -> None:
    """``docs/figures/predictive/envelope.json`` and ``bend_pace.json``
    (``analysis.envelope``): the offline optimum of a bend, solved again. IPOPT (MUMPS)
    repeats itself to the last digit here; relative 1e-4 leaves room for another
    platform's rounding, and the verdict, IPOPT's status and the grid must be equal. The
    iteration count and the solve time are not compared."""
    pytest.importorskip("casadi")
    from analysis.envelope import solve_bend

    options = {"lag_max": shipped["lag_max_m"]} if "lag_max_m" in shipped else {}
    now = solve_bend(shipped["cruise_speed_mps"], shipped["radius_m"], **options)
    for key in ("status", "solved", "achievable", "intervals", "soil"):
        assert now[key] == shipped[key], (case, key, now[key], shipped[key])
    numbers = {k: v for k, v in shipped.items()
               if k not in ("wall_s", "iterations", "case", "lag_max_m")
               and isinstance(v, int | float | list) and not isinstance(v, bool)}
    diffs = _differences(numbers, _as_json({k: now[k] for k in numbers}), 1e-4, 1e-9)
    assert diffs == [], (case, diffs)


def test_wong_reece_md_sinkage_summary_is_the_record() -> None:
    """``docs/wong-reece.md``'s summary of the sinkage (its ratio to the paper's static
    sinkage over three soils, and how much it varies with slip on LETE sand) is
    ``wong_reece.json``'s curves, to the digits written."""
    curves = json.loads((FIGURES / "wong_reece" / "wong_reece.json").read_text())["curves"]
    ratio = [np.asarray(c["wr_z"]) / np.asarray(c["bj_z"]) for c in curves.values()]
    lo, hi = min(float(r.min()) for r in ratio), max(float(r.max()) for r in ratio)
    lete = np.asarray(curves["lete-sand"]["wr_z"])
    spread = float((lete.max() - lete.min()) / lete.min())
    s = curves["lete-sand"]["s"]
    text = " ".join((DOCS / "wong-reece.md").read_text(encoding="utf-8").split())
    assert (f"**Sinkage** is {lo:.1f}–{hi:.1f} times the paper's static value" in text), (lo, hi)
    assert f"by up to {100 * spread:.0f} % of its smallest value" in text, spread
    assert f"slips, −1 to {s[-1]:g} (LETE sand)" in text and s[0] == -1.0
