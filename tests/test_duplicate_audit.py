"""tools/duplicate_audit.py: each line's category on a hand-made source, the listing's
parse, and the verdict of a pair."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

TOOL = Path(__file__).resolve().parents[1] / "tools" / "duplicate_audit.py"
_spec = importlib.util.spec_from_file_location("duplicate_audit", TOOL)
assert _spec is not None and _spec.loader is not None
da = importlib.util.module_from_spec(_spec)
sys.modules["duplicate_audit"] = da
_spec.loader.exec_module(da)

SOURCE = '''"""Module docstring."""
import math
from dataclasses import (
    dataclass,
)

__all__ = ["f"]
# a comment


@dataclass(frozen=True)
class P:
    """Doc."""

    a: float = 1.0
    B = 2


def f(
    x: float,
) -> float:
    """Doc."""
    r = x[IDX]
    y = math.sin(r)
    return y


math.cos(0.0)
TABLE = {
    # a comment inside a statement
    "a": 1,
}
# the end: a last line outside every statement
'''

EXPECTED = {
    1: "doc", 2: "import", 3: "import", 4: "import", 5: "import", 6: "doc", 7: "table",
    8: "doc", 9: "doc", 10: "doc", 11: "class", 12: "class", 13: "doc", 14: "doc",
    15: "field", 16: "field", 17: "doc", 18: "doc", 19: "signature", 20: "signature",
    21: "signature", 22: "doc", 23: "unpack", 24: "logic", 25: "logic", 26: "doc",
    27: "doc", 28: "logic", 29: "table", 30: "doc", 31: "table", 32: "table", 33: "doc",
}


def test_line_kinds_by_hand() -> None:
    kinds = da.line_kinds(SOURCE)
    assert {i: kinds[i] for i in EXPECTED} == EXPECTED


def test_parse_listing_reads_rows_and_skips_the_rest() -> None:
    text = ("45 pairs of places (200 files read), ...\n"
            "D1 a/b.py:10-24 ~ c.py:40-54 shape (+5 more runs)\n"
            " D12 x.py:1-6 ~ x.py:8-13\n"
            "left out: 6 runs\n")
    rows = da.parse_listing(text)
    assert [(r[0], r[1], r[2]) for r in rows] == [
        ("D1", da.Side("a/b.py", 10, 24), da.Side("c.py", 40, 54)),
        ("D12", da.Side("x.py", 1, 6), da.Side("x.py", 8, 13)),
    ]
    assert rows[0][3] == "shape (+5 more runs)"


def test_a_pair_shares_logic_only_when_both_sides_hold_logic(tmp_path: Path) -> None:
    (tmp_path / "m.py").write_text(SOURCE)
    listing = ("D1 m.py:19-25 ~ m.py:23-28\n"   # logic on both sides
               "D2 m.py:11-16 ~ m.py:19-25\n"   # a class body against a function
               "D3 m.py:19-25 ~ m.py:11-16\n")  # and the other way round
    p1, p2, p3 = da.audit(listing, tmp_path)
    assert p1.shares_logic and p1.kinds_a["logic"] == 2 and p1.kinds_b["logic"] == 3
    assert not p2.shares_logic and p2.kinds_a["field"] == 2
    assert not p3.shares_logic and p3.kinds_b["field"] == 2


def test_the_command_line_exits_1_on_shared_logic(tmp_path: Path, monkeypatch, capsys) -> None:
    import io

    (tmp_path / "m.py").write_text(SOURCE)
    monkeypatch.setattr("sys.stdin", io.StringIO("D1 m.py:19-25 ~ m.py:23-28\n"))
    assert da.main(["--root", str(tmp_path)]) == 1
    out = capsys.readouterr().out
    # lines 19-25 and 23-28: signature 3, doc 1 + 2, unpack 1 + 1, logic 2 + 3
    assert out.splitlines()[-1] == ("1 pairs: 1 share logic, 0 only declarations; lines by "
                                    "category: doc:3 signature:3 unpack:2 logic:5")
    monkeypatch.setattr("sys.stdin", io.StringIO("D2 m.py:11-16 ~ m.py:1-7\n"))
    assert da.main(["--root", str(tmp_path)]) == 0
