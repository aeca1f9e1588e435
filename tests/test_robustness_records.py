"""The committed lateral-law robustness study: its summary is what its runs say, and the
per-sample statements of ``docs/results.md`` and ``docs/robustness.md`` are in its runs.

``docs/figures/robustness/bend-lateral/`` keeps the study's ``runs.parquet`` (one row per
sample and stack; the SPEC beside it). This test recomputes from it what the summary
holds (passes per stack on the A and B blocks, the failures by mode, the paired counts)
and the statements the docs make about particular samples, exactly.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

STUDY = Path(__file__).resolve().parents[1] / "docs" / "figures" / "robustness" / "bend-lateral"


@pytest.fixture(scope="module")
def runs() -> pd.DataFrame:
    frame = pd.read_parquet(STUDY / "runs.parquet")
    return frame[frame["block"].isin(["A", "B"])]  # the pass rates' points


def _passed(runs: pd.DataFrame, stack: str) -> pd.Series:
    rows = runs[runs["stack"] == stack].set_index("sample")
    return (rows["stable"].astype(bool)) & (rows["status"] == "ok")


def test_the_summary_is_what_the_runs_give(runs: pd.DataFrame) -> None:
    summary = json.loads((STUDY / "summary.json").read_text(encoding="utf-8"))
    assert summary["complete"]
    for stack, row in summary["stacks"].items():
        passed = _passed(runs, stack)
        assert (row["runs"], row["stable"]) == (len(passed), int(passed.sum())), stack
        failed = runs[(runs["stack"] == stack) & ~runs["stable"].astype(bool)]
        assert sum(row["failures"].values()) == len(failed), stack
    for pair in summary["paired"]:
        a, b = _passed(runs, pair["a"]), _passed(runs, pair["b"])
        assert (pair["both_pass"], pair["only_a"], pair["only_b"], pair["neither"]) == (
            int((a & b).sum()), int((a & ~b).sum()), int((~a & b).sum()),
            int((~a & ~b).sum())), pair


def test_the_docs_per_sample_statements(runs: pd.DataFrame) -> None:
    """results.md (*The lateral law on its own*) and robustness.md, on the A and B
    blocks: `predictive/qp` passes every sample with d_ls >= K (112) and every one with
    mu_ls <= 0.45 (64); of the 39 stiff, grippy samples (mu_ls > 0.55, d_ls <= 0.006 m)
    `model-based/qp` passes 3 and `predictive/qp` 11; the predictive stack passes 50
    that `model-based/qp` fails and fails none it passes; its 46 failures have
    d_ls <= 0.0112 m and mu_ls >= 0.458."""
    samples = runs[runs["stack"] == "predictive/qp"].set_index("sample")
    K, d_ls, mu = (samples[f"terrain.soil.{k}"] for k in ("K", "d_ls", "mu_ls"))
    pred, mb = _passed(runs, "predictive/qp"), _passed(runs, "model-based/qp")
    assert (int((d_ls >= K).sum()), int(pred[d_ls >= K].sum())) == (112, 112)
    assert (int((mu <= 0.45).sum()), int(pred[mu <= 0.45].sum())) == (64, 64)
    stiff = (mu > 0.55) & (d_ls <= 0.006)
    assert (int(stiff.sum()), int(mb[stiff].sum()), int(pred[stiff].sum())) == (39, 3, 11)
    assert (int((pred & ~mb).sum()), int((mb & ~pred).sum())) == (50, 0)
    failed = ~pred
    assert int(failed.sum()) == 46
    assert d_ls[failed].max() <= 0.0112 and mu[failed].min() >= 0.458
