"""`vin inspect` reports where the scale came from; `--overlay` draws what was read."""

from __future__ import annotations

import numpy as np
from conftest import error_lines, vin
from PIL import Image, ImageDraw, ImageFont

from vin_doom.doom.scenario import read_scene_info
from vin_doom.plans.generator import generate_plan


def _plan_file(tmp_path, name="plan.png", fake_area=None):
    plan = generate_plan(2, 5)
    image = plan.image.copy()
    if fake_area is not None:
        # A printed room area the rooms do not have, on the empty page.
        ImageDraw.Draw(image).text(
            (20, 760), fake_area, fill=(30, 30, 30), font=ImageFont.load_default(size=16)
        )
    image.save(tmp_path / name)
    return plan


def test_inspect_reports_the_scale_source_spans_and_areas(tmp_path):
    plan = _plan_file(tmp_path)
    result = vin("inspect", "plan.png", "--overlay", "overlay.png", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    out = result.stdout
    scale = float(out.split("scale: ", 1)[1].split(" px/m", 1)[0])
    assert abs(scale / plan.px_per_m - 1) < 0.03
    assert "from dimensions" in out
    assert "spans agree" in out and " mm over " in out
    assert "of printed room areas" in out and "walls: " in out
    assert "warning" not in out


def test_overlay_tints_the_floor_and_marks_the_readings(tmp_path):
    plan = _plan_file(tmp_path)
    assert vin("inspect", "plan.png", "--overlay", "o.png", cwd=tmp_path).returncode == 0
    drawn = np.asarray(Image.open(tmp_path / "o.png").convert("RGB")).astype(int)
    original = np.asarray(plan.image).astype(int)
    assert drawn.shape == original.shape
    # Floor is tinted towards green, the page far outside is untouched.
    row, col = plan.rooms[0].centre
    assert drawn[row, col, 1] - drawn[row, col, 0] > original[row, col, 1] - original[row, col, 0]
    assert (drawn[:5, :5] == original[:5, :5]).all()
    # Agreeing dimension spans are drawn in green over the dimension lines on the page.
    greenish = (drawn[..., 1] > 120) & (drawn[..., 0] < 60) & (drawn[..., 2] < 60)
    rows, _ = np.nonzero(plan.free)
    assert greenish[: rows.min() - 10].sum() > 200


def test_inspect_and_build_warn_when_printed_areas_contradict_the_dimensions(tmp_path):
    _plan_file(tmp_path, fake_area="95.00 m2")
    result = vin("inspect", "plan.png", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "warning: scale sources disagree" in result.stdout
    built = vin("build-wads", "plan.png", "--out", "wads", "--no-view", cwd=tmp_path)
    assert built.returncode == 0, built.stderr
    assert "scale sources disagree" in built.stderr and "plan.png" in built.stderr
    info = read_scene_info(tmp_path / "wads" / "plan.json")
    assert info.scale_source == "dimensions"
    assert any("scale sources disagree" in w for w in info.warnings)


def test_an_absurd_given_scale_is_one_error_line_and_no_file(tmp_path):
    _plan_file(tmp_path)
    result = vin("inspect", "plan.png", "--px-per-m", "0.2", "--overlay", "o.png", cwd=tmp_path)
    assert result.returncode == 1
    (line,) = error_lines(result)
    assert line.startswith("error: plan.png: implausible scale")
    assert not (tmp_path / "o.png").exists()
    built = vin("build-wads", "plan.png", "--out", "wads", "--px-per-m", "0.2", cwd=tmp_path)
    assert built.returncode == 1 and "implausible scale" in built.stderr
    assert not (tmp_path / "wads" / "plan.wad").exists()
