"""Terrain: shapes, patch priority, validation; polygon membership against matplotlib."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from matplotlib.path import Path

from planar_sim import Polygon, Rectangle, Shape, SoilPatch, Terrain
from qprover.errors import ParameterError
from qprover.terramechanics import Soil, get_preset

SAND = Soil.paper_dry_sand()
CLAY = get_preset("lean-clay-wes-22")
LOAM = get_preset("sandy-loam-lll-15")


def test_rectangle_contains_its_closed_area() -> None:
    r = Rectangle(0.0, -1.0, 2.0, 1.0)
    assert r.contains(1.0, 0.0)
    assert r.contains(0.0, -1.0) and r.contains(2.0, 1.0)  # boundary included
    assert not r.contains(2.0 + 1e-12, 0.0) and not r.contains(1.0, -1.0 - 1e-12)
    assert r.bounds == (0.0, -1.0, 2.0, 1.0)
    assert isinstance(r, Shape)


def test_polygon_contains_a_concave_outline() -> None:
    # An L shape: the notch (1.5, 1.5) is outside.
    ell = Polygon([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)])
    assert ell.contains(0.5, 0.5) and ell.contains(0.5, 1.5) and ell.contains(1.5, 0.5)
    assert not ell.contains(1.5, 1.5) and not ell.contains(-0.1, 0.5) and not ell.contains(3, 3)
    assert ell.bounds == (0.0, 0.0, 2.0, 2.0)
    assert ell.vertices[1] == (2.0, 0.0)
    # Either orientation.
    assert Polygon(list(reversed(ell.vertices))).contains(0.5, 1.5)


@st.composite
def polygons_and_points(draw):
    n = draw(st.integers(3, 9))
    # A star-shaped polygon around the origin: sorted angles, random radii.
    angles = sorted(draw(st.lists(st.floats(0, 2 * math.pi, exclude_max=True),
                                  min_size=n, max_size=n, unique=True)))
    assume(min(np.diff([*angles, angles[0] + 2 * math.pi])) > 0.05)
    radii = draw(st.lists(st.floats(0.2, 3.0), min_size=n, max_size=n))
    verts = [(r * math.cos(a), r * math.sin(a)) for a, r in zip(angles, radii, strict=True)]
    px = draw(st.floats(-3.5, 3.5))
    py = draw(st.floats(-3.5, 3.5))
    return verts, (px, py)


@settings(max_examples=300, deadline=None)
@given(polygons_and_points())
def test_polygon_membership_matches_matplotlib(case) -> None:
    """Even-odd membership against matplotlib's Path (an independent implementation),
    away from the edges (within 1e-6 m either answer is right)."""
    verts, (x, y) = case
    path = Path(np.array([*verts, verts[0]]), closed=True)
    inside_big = path.contains_point((x, y), radius=1e-6)
    inside_small = path.contains_point((x, y), radius=-1e-6)
    assume(inside_big == inside_small)  # not within 1e-6 of an edge
    assert Polygon(verts).contains(x, y) == inside_big


@pytest.mark.parametrize(
    "verts",
    [
        [(0, 0), (1, 0)],
        [(0, 0), (1, 0), (2, 0)],  # collinear: no area
        [(0, 0), (1, 1), (2, 2)],  # collinear off the axes (the shoelace's signs)
        [(0, 0), (2, 1), (1, 1), (2, 1)],  # folds back on itself: no area
        [(0, 0), (1, 0), (float("nan"), 1)],
        [(0, 0), (1, 0), (1, math.inf)],
        [(0, 0), (1, 0), (1,)],
        [(0, 0), (1, 0), "ab"],
        None,
    ],
)
def test_bad_polygons_raise(verts) -> None:
    with pytest.raises(ParameterError, match="Polygon"):
        Polygon(verts)


@pytest.mark.parametrize(
    "args", [(1, 0, 0, 1), (1, 0, 1, 1), (0, 1, 1, 1), (0, 0, math.nan, 1),
             (0, 0, 1, math.inf)]
)
def test_bad_rectangles_raise(args) -> None:
    with pytest.raises(ParameterError, match="Rectangle"):
        Rectangle(*args)


def test_later_patches_win_and_the_default_fills_the_rest() -> None:
    big = SoilPatch(Rectangle(0, 0, 10, 10), CLAY)
    hole = SoilPatch(Polygon([(4, 4), (6, 4), (6, 6), (4, 6)]), LOAM)
    t = Terrain(SAND, [big, hole])
    assert t.soil_at(5, 5) is LOAM
    assert t.soil_at(1, 1) is CLAY
    assert t.soil_at(-1, 5) is SAND
    assert not t.is_uniform and t.soils == (SAND, CLAY, LOAM)
    reverse = Terrain(SAND, [hole, big])
    assert reverse.soil_at(5, 5) is CLAY  # the big patch is now on top
    assert t.patches == (big, hole)


def test_uniform_terrain_and_coercion() -> None:
    t = Terrain.uniform(SAND)
    assert t.is_uniform and t.soil_at(1e6, -1e6) is SAND and t.soils == (SAND,)
    assert Terrain.coerce(SAND) == t
    assert Terrain.coerce(t) is t
    with pytest.raises(ParameterError, match="terrain"):
        Terrain.coerce("sand")  # type: ignore[arg-type]


def test_bad_terrain_arguments_raise() -> None:
    with pytest.raises(ParameterError, match="default"):
        Terrain("sand")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match=r"patches\[0\]"):
        Terrain(SAND, [Rectangle(0, 0, 1, 1)])  # type: ignore[list-item]
    with pytest.raises(ParameterError, match="shape"):
        SoilPatch((0, 0, 1, 1), SAND)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="soil"):
        SoilPatch(Rectangle(0, 0, 1, 1), "clay")  # type: ignore[arg-type]


def test_terrain_is_immutable_and_equal_by_value() -> None:
    a = Terrain(SAND, [SoilPatch(Rectangle(0, 0, 1, 1), CLAY)])
    b = Terrain(SAND, (SoilPatch(Rectangle(0, 0, 1, 1), CLAY),))
    assert a == b
    with pytest.raises(AttributeError):
        a.default = CLAY  # type: ignore[misc]
