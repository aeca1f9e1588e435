"""``docs/allocation.md``'s accuracy columns, and its shares of requests that need the
exact allocator's enumeration, are what ``benchmarks/bench_allocation.py`` measures
today.

The benchmark's table gives, per allocator and back end, the largest wheel-force error
against ``qp-exact`` [N], the largest delivered-wrench error and the largest bound
violation [N] on its request stream. Times move with the machine; these columns do not
(the stream is seeded and every solver is deterministic), so a stale row (a back end
whose settings changed after the table was written) is a defect this test finds.

A cell above 1e-9 must round to the value written, at the digits written. A cell below
that is round-off (a few ulps of forces of tens of newtons), whose last digits may move
with a platform's floating point: it must be within a factor of 3 of the value written.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]
HEAD = "| allocator / back end | N | median [µs] |"


def _bench() -> ModuleType:
    path = ROOT / "benchmarks" / "bench_allocation.py"
    sys.path.insert(0, str(path.parent))
    try:
        spec = importlib.util.spec_from_file_location("bench_allocation", path)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(path.parent))
    return module


def _table() -> dict[str, list[str]]:
    """Row name -> its cells, from the accuracy table of ``docs/allocation.md``."""
    text = (ROOT / "docs" / "allocation.md").read_text(encoding="utf-8")
    lines = text[text.index(HEAD):].splitlines()[2:]
    rows = {}
    for line in lines:
        if not line.startswith("|"):
            break
        cells = [c.strip().replace("**", "") for c in line.strip("|").split("|")]
        rows[cells[0].strip("`")] = cells[1:]
    return rows


def _agrees(value: float, written: str) -> bool:
    """Whether a measured cell ``value`` is the ``written`` one (module docstring)."""
    target = float(written)
    if target < 1e-9:
        return value <= 3 * target if target > 0 else value < 1e-9 and value >= 0
    digits = len(written.split("e")[0].replace(".", "").lstrip("0"))
    return float(f"{value:.{digits}g}") == target


def test_the_agreement_rule_can_fail() -> None:
    assert _agrees(1.64e-6, "1.6e-6") and not _agrees(1.64e-6, "8.2e-6")
    assert _agrees(2.0e-13, "1.9e-13") and not _agrees(1e-12, "1.9e-13")
    assert _agrees(55.3, "55") and not _agrees(0.3, "0")


@pytest.mark.slow
def test_the_accuracy_columns_are_what_the_benchmark_measures() -> None:
    bench = _bench()
    from qprover.allocation.exact import SaturatedQPExact

    table = _table()
    stream = bench.make_stream(10_000)
    oracle = SaturatedQPExact(bench.VEHICLE)
    rows = bench.allocator_rows(10_000)
    assert sorted(name for name, _, _ in rows) == sorted(table), "rows of the table"
    checked = 0
    for name, alloc, count in rows:
        n, dx_cell, dw_cell, bound_cell = (table[name][0], table[name][4], table[name][5],
                                           table[name][6])
        assert int(n.replace(",", "")) == count, (name, n)
        dx, dw, bound, fallbacks, _ = bench.accuracy(
            alloc, oracle, stream[:min(count, bench.ACCURACY_REQUESTS)])
        assert fallbacks == 0, name
        measured = {"dx": (dx, dx_cell), "wrench": (dw, dw_cell), "bound": (bound, bound_cell)}
        for what, (value, cell) in measured.items():
            if cell in ("", "reference", "(ignores bounds)"):
                assert what != "bound", (name, cell)  # every row gives its bound violation
                if cell == "reference":
                    assert value == 0.0, name
                continue
            assert math.isfinite(value) and _agrees(value, cell), (name, what, value, cell)
            checked += 1
    assert checked >= 3 * (len(rows) - 3) + 3, checked


@pytest.mark.slow
def test_the_enumeration_shares_are_what_the_benchmark_measures() -> None:
    """``docs/allocation.md``'s shares of wide requests on which ``qp-exact``'s walk
    cycles and the enumeration answers, per weight set, and the most cells the walk
    took: ``bench_allocation.enumeration_study`` on ``make_wide_stream(30_000)``."""
    bench = _bench()
    text = " ".join((ROOT / "docs" / "allocation.md").read_text(encoding="utf-8").split())
    shares = bench.enumeration_study(bench.make_wide_stream(30_000))
    (neutral, n_most), (moment, m_most), (force, f_most) = shares.values()
    assert (f"the enumeration was needed on {100 * neutral:.1f} % at the neutral weights, "
            f"{100 * moment:.1f} % under the moment priority (1, 4/b) and {100 * force:.1f} "
            "% under a force priority (3, 1/b); the walk itself took up to "
            f"{n_most}, {m_most} and {f_most} cells") in text, shares
