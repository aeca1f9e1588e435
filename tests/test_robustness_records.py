"""The committed robustness studies that keep their runs (the bend, the lateral law, the
Wong-Reece plant, the lane change): each summary is what its runs say, and the
per-sample statements of ``docs/results.md`` and ``docs/robustness.md`` are in the runs.

``docs/figures/robustness/<study>/`` keeps the study's ``runs.parquet`` (one row per
sample and stack; the SPEC beside it). These tests recompute from it what the summary
holds (passes per stack on the pass rates' points, the failures by mode, the paired
counts) and the statements the docs make about particular samples, exactly.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

FIGURES = Path(__file__).resolve().parents[1] / "docs" / "figures" / "robustness"
STUDY = FIGURES / "bend-lateral"


def _runs(study: Path) -> pd.DataFrame:
    """The runs of the pass rates: the A and B blocks of a Saltelli design, or all of a
    Latin hypercube's."""
    frame = pd.read_parquet(study / "runs.parquet")
    if "block" not in frame.columns:
        return frame
    return frame[frame["block"].isin(["A", "B"])]


@pytest.fixture(scope="module")
def runs() -> pd.DataFrame:
    return _runs(STUDY)


def _passed(runs: pd.DataFrame, stack: str) -> pd.Series:
    rows = runs[runs["stack"] == stack].set_index("sample")
    return (rows["stable"].astype(bool)) & (rows["status"] == "ok")


@pytest.mark.parametrize("name", ["bend", "bend-lateral", "bend-wong-reece", "lane-change"])
def test_the_summary_is_what_the_runs_give(name: str) -> None:
    runs = _runs(FIGURES / name)
    summary = json.loads((FIGURES / name / "summary.json").read_text(encoding="utf-8"))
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


def test_the_bend_studys_per_sample_statements() -> None:
    """results.md (*Robustness to soil uncertainty*, the bend) and robustness.md: the
    baseline's 26 passes all have c > 2,750 Pa (7 of the 64 samples in (2750, 3875] Pa,
    19 of the 64 above) and none K > 0.016 m; every failure of a model-based or adaptive
    run, over the whole design, has K > 0.023 m and c < 1,900 Pa; the one sample every
    stack but the predictive one fails is sample 551 of the B block (c = 859 Pa,
    phi = 0.48 rad, K = 0.0299 m)."""
    runs = _runs(FIGURES / "bend")
    samples = runs[runs["stack"] == "baseline"].set_index("sample")
    c, phi, K = (samples[f"terrain.soil.{k}"] for k in ("c", "phi", "K"))
    base = _passed(runs, "baseline")
    assert int(base.sum()) == 26 and c[base].min() > 2750.0 and K[base].max() <= 0.016
    middle, above = (c > 2750.0) & (c <= 3875.0), c > 3875.0
    assert (int((base & middle).sum()), int(middle.sum())) == (7, 64)
    assert (int((base & above).sum()), int(above.sum())) == (19, 64)
    design = pd.read_parquet(FIGURES / "bend" / "runs.parquet")
    fixed = ("model-based/qp", "model-based/pinv", "adaptive/qp")
    failed = design[design["stack"].isin(fixed) & ~design["stable"].astype(bool)]
    assert len(failed) > 0
    assert failed["terrain.soil.K"].min() > 0.023 and failed["terrain.soil.c"].max() < 1900.0
    every = ~base
    for stack in fixed:
        every &= ~_passed(runs, stack)
    assert list(every[every].index) == [551] and bool(_passed(runs, "predictive/qp")[551])
    assert samples.loc[551, "block"] == "B"
    assert (round(c[551]), round(phi[551], 2), round(K[551], 4)) == (859, 0.48, 0.0299)


def test_the_wong_reece_and_lane_change_per_sample_statements() -> None:
    """results.md: on the Wong-Reece plant `model-based/qp` passes 0/65 samples with
    K <= 0.009 m, 7/45 in (0.009, 0.012], 26/46 in (0.012, 0.016] and 60/100 above;
    `adaptive/qp` none up to 0.012 m and 64/100 above 0.016 m; with c > 3,875 Pa 42/64
    and 28/64 pass. On the lane change `adaptive/qp`'s rms is lower than
    `model-based/qp`'s on 57 % of the samples, with a median ratio of 0.82."""
    runs = _runs(FIGURES / "bend-wong-reece")
    samples = runs[runs["stack"] == "model-based/qp"].set_index("sample")
    K, c = samples["terrain.soil.K"], samples["terrain.soil.c"]
    mb, ad = _passed(runs, "model-based/qp"), _passed(runs, "adaptive/qp")
    bins = [(K <= 0.009), (K > 0.009) & (K <= 0.012), (K > 0.012) & (K <= 0.016), K > 0.016]
    assert [(int(mb[b].sum()), int(b.sum())) for b in bins] == [(0, 65), (7, 45), (26, 46),
                                                               (60, 100)]
    assert int(ad[K <= 0.012].sum()) == 0 and int(ad[K > 0.016].sum()) == 64
    cohesive = c > 3875.0
    assert (int(mb[cohesive].sum()), int(ad[cohesive].sum()), int(cohesive.sum())) == (42, 28, 64)
    lane = _runs(FIGURES / "lane-change")
    rms = {s: lane[lane["stack"] == s].set_index("sample")["rms_cross_track_m"]
           for s in ("adaptive/qp", "model-based/qp")}
    ratio = rms["adaptive/qp"] / rms["model-based/qp"]
    assert round(100 * float((ratio < 1).mean())) == 57 and round(float(ratio.median()), 2) == 0.82


PREDICTIVE = FIGURES.parent / "predictive" / "robustness"


@pytest.mark.parametrize("name", ["wong-reece-predictive-release", "wong-reece-predictive"])
def test_the_predictive_wong_reece_summaries_are_what_the_runs_give(name: str) -> None:
    runs = _runs(PREDICTIVE / name)
    summary = json.loads((PREDICTIVE / name / "summary.json").read_text(encoding="utf-8"))
    passed = _passed(runs, "predictive/qp")
    row = summary["stacks"]["predictive/qp"]
    assert summary["complete"] and (row["runs"], row["stable"]) == (256, int(passed.sum()))


def test_the_predictive_wong_reece_statements() -> None:
    """robustness.md and results.md (*Structural mismatch*): on the soils of the
    Wong-Reece study, `predictive/qp` passes 242/256 with the stall guard's release
    (the default), 228 without its hysteresis; the pairs against `model-based/qp` are
    93 / 0 / 149 / 14 (93 / 0 / 135 / 28 without), and between the two rules
    228 / 0 / 14 / 14; its median rms cross-track is 0.189 m (0.188 without; a median
    paired ratio of 0.995 over the 228 samples both pass); every
    failure has K <= 0.0075 m; it passes 51 of the 65 samples with K <= 0.009 m (37
    without) and all 191 above; the plan drove 96 of the 242 passed runs."""
    release = _runs(PREDICTIVE / "wong-reece-predictive-release").set_index("sample")
    before = _runs(PREDICTIVE / "wong-reece-predictive").set_index("sample")
    fixed = _runs(FIGURES / "bend-wong-reece")
    mb = _passed(fixed, "model-based/qp")
    assert (release["terrain.soil.K"] == mb.index.map(
        fixed[fixed["stack"] == "model-based/qp"].set_index("sample")["terrain.soil.K"])).all()
    now, then = release["stable"].astype(bool), before["stable"].astype(bool)
    assert (int(now.sum()), int(then.sum())) == (242, 228)

    def pairs(a: pd.Series, b: pd.Series) -> tuple[int, int, int, int]:
        return (int((a & b).sum()), int((a & ~b).sum()), int((~a & b).sum()),
                int((~a & ~b).sum()))

    assert pairs(mb, now) == (93, 0, 149, 14) and pairs(mb, then) == (93, 0, 135, 28)
    assert pairs(then, now) == (228, 0, 14, 14)
    assert round(float(release["rms_cross_track_m"].median()), 3) == 0.189
    assert round(float(before["rms_cross_track_m"].median()), 3) == 0.188
    ratio = release["rms_cross_track_m"] / before["rms_cross_track_m"]
    assert round(float(ratio[now & then].median()), 3) == 0.995
    K = release["terrain.soil.K"]
    assert K[~now].max() <= 0.0075
    stiff = K <= 0.009
    assert (int(now[stiff].sum()), int(then[stiff].sum()), int(stiff.sum())) == (51, 37, 65)
    assert (int(now[~stiff].sum()), int((~stiff).sum())) == (191, 191)
    summary = json.loads((PREDICTIVE / "wong-reece-predictive-release" / "summary.json")
                         .read_text(encoding="utf-8"))
    assert summary["stacks"]["predictive/qp"]["stable_plan_driven"] == 96


def test_how_much_of_the_predictive_wong_reece_run_is_the_mpc() -> None:
    """results.md (*How much of that is the MPC*): over the 242 passed runs of the
    default stack the plan's share of the periods has a median of 0.87, a 10th
    percentile of 0.58 and a minimum of 0.43, below 0.5 in 11 and at least 0.9 in 96;
    the 14 failures have shares of 0.46-0.60; no solve failed."""
    runs = _runs(PREDICTIVE / "wong-reece-predictive-release")
    passed = runs["stable"].astype(bool)
    share = runs["mpc_active_fraction"]
    ok = share[passed]
    assert (round(float(ok.median()), 2), round(float(ok.quantile(0.1)), 2),
            round(float(ok.min()), 2)) == (0.87, 0.58, 0.43)
    assert (int((ok < 0.5).sum()), int((ok >= 0.9).sum())) == (11, 96)
    assert (round(float(share[~passed].min()), 2), round(float(share[~passed].max()), 2)) == (
        0.46, 0.60)
    assert int(runs["mpc_fallback_count"].max()) == 0
