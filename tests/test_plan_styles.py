"""Plans drawn in other styles (walls, fonts, labels): the same apartment, read at its true size."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, vin

from vin_doom.plans.generator import (
    DrawingStyle,
    font_path,
    generate_plan,
    generate_plan_set,
    plan_seed,
    varied_style,
)
from vin_doom.plans.image import image_to_mask
from vin_doom.world.grid import grid_from_mask

THIN = DrawingStyle(exterior_wall_m=0.1, interior_wall_m=0.1)
THICK = DrawingStyle(exterior_wall_m=0.3, interior_wall_m=0.3)


def _map_size_m(mask) -> tuple[float, float]:
    """Width and height (m) of the scene's navigable cells."""
    grid, _ = grid_from_mask(mask)
    rows, cols = np.nonzero(grid.free)
    units_per_m = mask.px_per_m * mask.units_per_px
    cell_m = grid.cell / units_per_m
    return (cols.max() - cols.min() + 1) * cell_m, (rows.max() - rows.min() + 1) * cell_m


def test_a_style_keeps_the_layout_and_the_scale():
    plain, thin = generate_plan(3, 4), generate_plan(3, 4, style=THIN)
    assert thin.px_per_m == plain.px_per_m
    assert [r.rect for r in thin.rooms] == [r.rect for r in plain.rooms]
    # Thinner walls leave more floor inside the same centre lines.
    assert thin.free.sum() > plain.free.sum()


def test_the_default_style_draws_the_shipped_plans():
    shipped = REPO / "plans" / "2bed-07.png"
    drawn = generate_plan(2, plan_seed(0, 2, 7), style=DrawingStyle()).image
    assert np.array_equal(np.asarray(drawn), np.asarray(_read(shipped)))


def _read(path):
    from PIL import Image

    with Image.open(path) as image:
        return image.convert("RGB")


@pytest.mark.parametrize("bedrooms, seed", [(2, 11), (4, 3)])
def test_thin_and_thick_walls_give_maps_of_the_same_size(bedrooms, seed):
    thin = generate_plan(bedrooms, seed, style=THIN)
    thick = generate_plan(bedrooms, seed, style=THICK)
    masks = [image_to_mask(np.asarray(p.image)) for p in (thin, thick)]
    assert [m.scale_source for m in masks] == ["dimensions", "dimensions"]
    for mask, plan in zip(masks, (thin, thick)):
        assert mask.px_per_m == pytest.approx(plan.px_per_m, rel=0.03)
    (w_thin, h_thin), (w_thick, h_thick) = (_map_size_m(m) for m in masks)
    assert w_thin == pytest.approx(w_thick, rel=0.03)
    assert h_thin == pytest.approx(h_thick, rel=0.03)
    # The wall-thickness guess alone would have made them 3x apart.
    walls = [m.evidence.walls_px_per_m for m in masks]
    assert walls[1] / walls[0] > 2


def test_fonts_sizes_and_labels_vary_and_are_read():
    styles = [varied_style(plan_seed(0, k, n)) for k in range(1, 5) for n in range(1, 21)]
    assert {s.exterior_wall_m for s in styles} == {0.1, 0.16, 0.24, 0.3}
    assert len({s.font for s in styles}) == 4 and len({s.dim_font_px for s in styles}) >= 5
    assert {s.areas for s in styles} == {True, False}
    assert {s.dimensions for s in styles} == {True, False}
    for style in styles:
        assert style.font is None or Path(style.font).is_file()
    # A serif face at a large size, areas off: the dimensions alone set the scale.
    style = DrawingStyle(font=font_path("DejaVuSerif.ttf"), dim_font_px=16, areas=False)
    plan = generate_plan(1, 2, style=style)
    mask = image_to_mask(np.asarray(plan.image))
    assert mask.scale_source == "dimensions" and mask.evidence.drawing.areas == ()
    assert mask.px_per_m == pytest.approx(plan.px_per_m, rel=0.03)


def test_a_plan_without_dimensions_or_areas_falls_back_to_the_walls_and_says_so(tmp_path):
    plan = generate_plan(2, 8, style=DrawingStyle(dimensions=False, areas=False))
    plan.image.save(tmp_path / "bare.png")
    result = vin("inspect", "bare.png", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "from walls" in result.stdout
    assert "warning: no legible dimension numbers: scale from the wall thickness" in result.stdout
    scale = float(result.stdout.split("scale: ", 1)[1].split(" px/m", 1)[0])
    assert scale == pytest.approx(plan.px_per_m, rel=0.1)  # 0.24 m walls: the guess holds


def test_build_wads_says_when_the_scale_is_the_wall_guess(tmp_path):
    plan = generate_plan(1, 6, style=DrawingStyle(dimensions=False, areas=False))
    plan.image.save(tmp_path / "bare.png")
    built = vin("build-wads", "bare.png", "--out", "wads", "--no-view", cwd=tmp_path)
    assert built.returncode == 0, built.stderr
    assert "warning: bare.png: no legible dimension numbers" in built.stderr
    assert '"px_per_m_source": "walls"' in (tmp_path / "wads" / "bare.json").read_text()


def test_vin_plans_generate_varied(tmp_path):
    result = vin("plans", "generate", "out", "--per-set", "1", "--varied", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    written = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert written == [f"{k}bed-01.png" for k in (1, 2, 3, 4)]
    expected = generate_plan(2, plan_seed(0, 2, 1), style=varied_style(plan_seed(0, 2, 1)))
    assert np.array_equal(
        np.asarray(_read(tmp_path / "out" / "2bed-01.png")), np.asarray(expected.image)
    )


def test_varied_plan_set_differs_from_the_plain_one(tmp_path):
    plain = generate_plan_set(tmp_path / "plain", per_set=1)
    varied = generate_plan_set(tmp_path / "varied", per_set=1, varied=True)
    assert [p.name for p in plain] == [p.name for p in varied]
    assert any(a.read_bytes() != b.read_bytes() for a, b in zip(plain, varied))
    again = generate_plan_set(tmp_path / "again", per_set=1, varied=True)
    assert all(a.read_bytes() == b.read_bytes() for a, b in zip(varied, again))
