"""The cheap stability-map SPEC that the stability-map and study-CLI tests share."""

from __future__ import annotations

import textwrap
from pathlib import Path

# A cheap bend: 0.1 m clothoids, a 0.6 rad turn, 2 m/s^2 ramp, 1.5 s after the bend.
_CHEAP = textwrap.dedent("""\
    name = "cheap"
    base = "paper-right-bend"
    overrides = ["reference.clothoid_length=0.1", "reference.angle=0.6",
                 "reference.accel=2.0"{extra}]
    stacks = ["model-based/pinv"]
    soils = ["paper-dry-sand"]

    [grid]
    cruise_speed = [1.0, 1.5, 2.0]
    radius = [0.5, 1.0, 1.5]

    [duration]
    after_bend_s = {after}
    """)


def cheap_spec(after: float = 1.5, extra: str = "") -> str:
    """The SPEC text: a 3 x 3 grid, one stack, one soil, ``after`` [s] after the bend;
    ``extra`` is appended to the override list (``', "key=value"'``)."""
    return _CHEAP.format(after=after, extra=extra)


def write_spec(tmp_path: Path, text: str | None = None, after: float = 1.5,
               extra: str = "") -> Path:
    """Write ``text`` (default :func:`cheap_spec`) to ``tmp_path / "spec.toml"``."""
    p = tmp_path / "spec.toml"
    p.write_text(text if text is not None else cheap_spec(after, extra))
    return p
