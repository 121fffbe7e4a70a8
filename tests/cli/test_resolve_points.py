"""Trim points from a grid name or from speeds x altitudes (``pilotclone.sim.grids``)."""

from __future__ import annotations

import pytest

from pilotclone.errors import PilotcloneError, UnknownNameError
from pilotclone.sim.grids import (
    DEFAULT_GRID,
    RANDOM_BOX,
    GridSpecError,
    TrimPoints,
    grid_names,
    parse_values,
    resolve_points,
    spec_points,
)


def test_a_named_grid_and_the_default() -> None:
    p = resolve_points("heldout72")
    assert isinstance(p, TrimPoints) and p.name == "heldout72"
    assert len(p.speeds_fps) == len(p.altitudes_ft) == 72
    assert all(isinstance(v, float) for v in p.speeds_fps + p.altitudes_ft)
    d = resolve_points()
    assert d.name == DEFAULT_GRID == "thesis56" and len(d.speeds_fps) == 56
    assert resolve_points(default="thesis147").name == "thesis147"
    assert resolve_points("").name == DEFAULT_GRID  # an empty name means none, as before


def test_speeds_times_altitudes_speed_major() -> None:
    s, a, name = resolve_points(None, "600,700", "10000:12000:1000")
    assert name == "custom"
    assert s == [600.0, 600.0, 600.0, 700.0, 700.0, 700.0]
    assert a == [10000.0, 11000.0, 12000.0] * 2


def test_a_grid_with_speeds_and_altitudes_is_refused() -> None:
    with pytest.raises(GridSpecError, match="name two sets of trim points; give one"):
        resolve_points("thesis147", "650", "15000")


def test_unknown_grid_names_the_valid_ones() -> None:
    with pytest.raises(UnknownNameError) as e:
        resolve_points("big")
    assert str(e.value) == (
        "unknown grid 'big'; valid: thesis56, thesis147, heldout72, random:N[:SEED]"
    )
    assert e.value.valid == (*grid_names(), "random:N[:SEED]")


@pytest.mark.parametrize(("speeds", "altitudes"), [("700", None), (None, "15000")])
def test_speeds_without_altitudes_or_the_reverse(speeds, altitudes) -> None:
    with pytest.raises(GridSpecError) as e:
        resolve_points(None, speeds, altitudes)
    assert str(e.value) == "give both --speeds and --altitudes (or a --grid)"


@pytest.mark.parametrize(
    ("speeds", "altitudes", "bad"),
    [
        ("7x0", "15000", "--speeds"),
        ("900:600:50", "15000", "--speeds"),
        ("700", "10000:20000:0", "--altitudes"),
        ("700", ",", "--altitudes"),
        ("nan", "15000", "--speeds"),
    ],
)
def test_a_malformed_list_names_its_option_and_the_accepted_forms(speeds, altitudes, bad) -> None:
    with pytest.raises(GridSpecError) as e:
        resolve_points(None, speeds, altitudes)
    text = speeds if bad == "--speeds" else altitudes
    assert str(e.value) == (
        f"{bad}: expected a comma list (600,650) or start:stop:step with step > 0 "
        f"(600:900:50), got {text!r}"
    )


def test_grid_spec_error_is_a_value_error_and_a_pilotclone_error() -> None:
    # parse_values' callers catch ValueError; the command line catches PilotcloneError
    with pytest.raises(ValueError, match="start:stop:step"):
        parse_values("600:900:-50", "--speeds")
    assert issubclass(GridSpecError, PilotcloneError)


def test_random_points_are_seeded_in_the_heldout_box_and_off_every_grid() -> None:
    p = resolve_points("random:44:0")
    assert p.name == "random44-seed0" and len(p.speeds_fps) == len(p.altitudes_ft) == 44
    assert resolve_points("random:44:0") == p  # the same points every time
    assert resolve_points("random:44") == p  # the seed defaults to 0
    assert resolve_points("random:44:1").speeds_fps != p.speeds_fps
    assert RANDOM_BOX == ((575.0, 925.0), (9500.0, 20500.0))
    (s0, s1), (a0, a1) = RANDOM_BOX
    assert all(s0 <= s <= s1 for s in p.speeds_fps) and all(a0 <= a <= a1 for a in p.altitudes_ft)
    on_grids = {(s, a) for g in grid_names() for s, a in zip(*resolve_points(g)[:2], strict=True)}
    assert not on_grids & set(zip(p.speeds_fps, p.altitudes_ft, strict=True))
    # spread over the box, not bunched: every quarter of the speed range holds points
    quarters = {min(int(4 * (s - s0) / (s1 - s0)), 3) for s in p.speeds_fps}
    assert quarters == {0, 1, 2, 3}
    # rounded so a table of them reads back exactly
    assert all(round(s, 1) == s for s in p.speeds_fps)
    assert all(a == int(a) for a in p.altitudes_ft)


def test_spec_points_reads_names_random_and_speeds_at_altitudes() -> None:
    assert spec_points("heldout72") == resolve_points("heldout72")
    assert spec_points("random:5:3") == resolve_points("random:5:3")
    assert spec_points("600,700@10000") == TrimPoints([600.0, 700.0], [10000.0] * 2, "custom")


@pytest.mark.parametrize("bad", ["random:", "random:0", "random:10001", "random:4:-1",
                                 "random:x", "random:4:2:1", "random:4.5"])  # fmt: skip
def test_a_malformed_random_grid_names_the_form(bad) -> None:
    with pytest.raises(GridSpecError) as e:
        resolve_points(bad)
    assert str(e.value) == (
        f"grid {bad!r}: expected random:N[:SEED] with 1 <= N <= 10,000 and SEED >= 0 (random:44:0)"
    )


def test_random_points_have_no_axes() -> None:
    from pilotclone.sim.grids import grid_axes

    with pytest.raises(GridSpecError, match="random points have no axes; give a named grid"):
        grid_axes("random:4:0")
