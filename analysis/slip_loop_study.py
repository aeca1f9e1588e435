"""The slip-loop study's files: margins.json, loopshaped.json, margin maps, Bode, Nyquist.

:func:`qprover.slip_loop.slip_loop_study` computes the study (data and figures, no
files); :func:`write_slip_loop_study` runs it and writes it into a folder, which is what
``qprover analyze slip-loop`` does. It reproduces the figures of ``docs/stability.md``::

    .venv/bin/python -m analysis.slip_loop_study --out out/slip_loop [--soil NAME]
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from planar_sim.runner import write_text_atomic
from qprover.slip_loop import SlipLoopStudy, slip_loop_study
from qprover.terramechanics import preset_names

__all__ = ["main", "write_slip_loop_study", "write_study"]

Progress = Callable[[str, int, int], None]


def write_study(study: SlipLoopStudy, out: str | Path, *, figures: bool = True,
                progress: Progress | None = None) -> list[Path]:
    """Write a computed study into ``out`` (created); return the files written."""
    outp = Path(out)
    outp.mkdir(parents=True, exist_ok=True)

    files = [write_text_atomic(outp / "margins.json", json.dumps(study.margins_record(), indent=1)),
             write_text_atomic(outp / "loopshaped.json",
                               json.dumps(study.loopshaped_record(), indent=1)),
             write_text_atomic(outp / "critical_speeds.json",
                               json.dumps(study.critical_speeds_record(), indent=1)),
             write_text_atomic(outp / "point_margins.json",
                               json.dumps(study.point_margins_record(), indent=1))]
    if figures:
        from planar_sim.plots import save_figure

        for name, fig in study.figures(progress):
            files.append(save_figure(fig, outp / name, dpi=110))
    return files


def write_slip_loop_study(out: str | Path, *, figures: bool = True,
                          progress: Progress | None = None,
                          **options: Any) -> tuple[SlipLoopStudy, list[Path]]:
    """Compute the study (``options`` as in :func:`qprover.slip_loop.slip_loop_study`)
    and write it into ``out``; return the study and the files written."""
    study = slip_loop_study(progress=progress, **options)
    return study, write_study(study, out, figures=figures, progress=progress)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m analysis.slip_loop_study",
                                 description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--soil", default="paper-dry-sand", choices=preset_names())
    ap.add_argument("--rate", type=float, default=1000.0, help="control rate [Hz]")
    ap.add_argument("--no-figures", action="store_true", help="write the JSON files only")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    study, files = write_slip_loop_study(args.out, soil=args.soil, rate_hz=args.rate,
                                         figures=not args.no_figures)
    print(study.summary())
    print(f"wrote {len(files)} files to {args.out} in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
