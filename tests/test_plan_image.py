"""Raster plan -> navigable mask: synthetic drawings and the four reference plans."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import reference_path
from PIL import Image, ImageDraw
from scipy import ndimage as ndi
from skimage.draw import polygon

from vin_doom.plans import image as plan_image
from vin_doom.plans.image import image_to_mask, load_image_plan
from vin_doom.plans.load import load_plan
from vin_doom.plans.plan import DEFAULT_UNITS_PER_M, PlanError, PlanMask

WALL = (112, 113, 118)  # the references' wall grey (slightly blue)
WALL_EDGE = (68, 68, 70)
WOOD = (204, 162, 112)
TILE = (245, 241, 229)
KITCHEN = (134, 127, 121)  # as dark as a wall, but warm
WALL_PX = 12

ANNOTATION_DIR = Path(__file__).resolve().parent / "data" / "reference_annotations"


def _apartment(
    *,
    window: bool = True,
    entrance: bool = True,
    margin: int = 40,
    first_fill: tuple[int, int, int] = TILE,
    second_fill: tuple[int, int, int] = WOOD,
) -> Image.Image:
    """Two rooms side by side (tile | second fill), an interior door, a window, an entrance.

    Outer wall box: rows margin..margin+200, cols margin..margin+320, walls WALL_PX.
    """
    h, w = 200, 320
    image = Image.new("RGB", (w + 2 * margin, h + 2 * margin), "white")
    d = ImageDraw.Draw(image)
    top, left = margin, margin
    bottom, right = top + h, left + w
    mid = left + w // 2
    d.rectangle((left, top, right - 1, bottom - 1), fill=WALL)
    d.rectangle((left, top, right - 1, bottom - 1), outline=WALL_EDGE)
    d.rectangle(
        (left + WALL_PX, top + WALL_PX, mid - WALL_PX // 2 - 1, bottom - WALL_PX - 1),
        fill=first_fill,
    )
    d.rectangle(
        (mid + WALL_PX // 2, top + WALL_PX, right - WALL_PX - 1, bottom - WALL_PX - 1),
        fill=second_fill,
    )
    # Interior door: a 40 px gap in the middle wall, with a door leaf and an arc.
    d.rectangle((mid - WALL_PX // 2, top + 80, mid + WALL_PX // 2 - 1, top + 119), fill=first_fill)
    d.line((mid, top + 80, mid + 40, top + 80), fill=(90, 90, 90), width=1)
    d.arc((mid - 40, top + 40, mid + 40, top + 120), 270, 360, fill=(150, 150, 150))
    if window:
        # Window in the top wall of the right room: a white gap with three thin lines.
        x0, x1 = mid + 50, mid + 110
        d.rectangle((x0, top, x1, top + WALL_PX - 1), fill="white")
        for y in (top, top + WALL_PX // 2, top + WALL_PX - 1):
            d.line((x0, y, x1, y), fill=(200, 200, 200), width=1)
    if entrance:
        # Entrance door in the bottom wall of the left room, arc swinging inside.
        x0 = left + 50
        d.rectangle((x0, bottom - WALL_PX, x0 + 44, bottom - 1), fill="white")
        d.line((x0, bottom - WALL_PX // 2, x0 + 44, bottom - WALL_PX // 2), fill=(200, 200, 200))
        d.arc((x0 - 44, bottom - 56, x0 + 44, bottom + 32), 270, 360, fill=(160, 160, 160))
    # Dimension line and numbers on the page, as in real plans.
    d.line((left, top - 20, right, top - 20), fill=(60, 60, 60), width=1)
    d.text((left + 140, top - 34), "9553", fill="black")
    return image


def _centre_left(margin: int = 40) -> tuple[int, int]:
    return margin + 100, margin + 60


def _centre_right(margin: int = 40) -> tuple[int, int]:
    return margin + 100, margin + 260


def _mask(image: Image.Image, **kwargs: float) -> PlanMask:
    # No text recognition: these drawings test the floor, not the scale reader.
    return image_to_mask(np.asarray(image.convert("RGB")), texts=(), **kwargs)


def _component(free: np.ndarray, point: tuple[int, int]) -> np.ndarray:
    labels, _ = ndi.label(free)
    assert labels[point] > 0, f"{point} is not free"
    return labels == labels[point]


def test_two_rooms_connect_through_the_door_and_the_page_is_outside() -> None:
    mask = _mask(_apartment())
    assert mask.free.shape == (280, 400)
    room = _component(mask.free, _centre_left())
    assert room[_centre_right()], "the interior door must connect both rooms"
    assert not mask.free[:40].any() and not mask.free[-40:].any()
    assert not mask.free[:, :40].any() and not mask.free[:, -40:].any()
    # The door gap itself is floor.
    assert mask.free[40 + 100, 40 + 160]


def test_window_and_entrance_do_not_connect_inside_to_outside() -> None:
    mask = _mask(_apartment(window=True, entrance=True))
    room = _component(mask.free, _centre_left())
    assert not room[0, 0]
    # Nothing free in or just inside the window and the entrance gaps.
    top = 40
    assert not mask.free[top : top + WALL_PX + 2, 40 + 160 + 50 : 40 + 160 + 111].any()
    bottom = 40 + 200
    assert not mask.free[bottom - WALL_PX - 2 : bottom, 40 + 50 : 40 + 95].any()
    # ... but the rooms are mostly still there.
    assert room.sum() > 0.7 * (320 - 3 * WALL_PX) * (200 - 2 * WALL_PX)


def test_text_and_thin_lines_inside_a_room_are_not_walls() -> None:
    image = _apartment()
    d = ImageDraw.Draw(image)
    d.text((70, 90), "客厅 29.46", fill="black")
    d.text((70, 110), "LIVING 29.46 m2", fill="black")
    d.line((60, 160, 180, 160), fill=(40, 40, 40), width=2)
    mask = _mask(image)
    assert mask.free[75:125, 60:180].mean() > 0.97
    assert mask.free[155:166, 60:180].all()


def test_thin_partition_wall_stays_a_wall() -> None:
    image = _apartment()
    d = ImageDraw.Draw(image)
    # Outer walls 12 px, a 5 px partition splitting the left room, with a door.
    d.rectangle((52, 150, 196, 154), fill=WALL)
    d.line((52, 150, 196, 150), fill=WALL_EDGE)
    d.line((52, 154, 196, 154), fill=WALL_EDGE)
    d.rectangle((60, 150, 99, 154), fill=TILE)
    mask = _mask(image)
    assert not mask.free[150:155, 110:190].any()
    assert _component(mask.free, (100, 120))[(180, 120)], "the partition door must be open"


def test_dark_warm_kitchen_fill_is_floor_not_wall() -> None:
    mask = _mask(_apartment(second_fill=KITCHEN))
    room = _component(mask.free, _centre_right())
    assert room[_centre_left()]
    assert room.sum() > 0.7 * (320 - 3 * WALL_PX) * (200 - 2 * WALL_PX)


def test_plan_touching_the_image_border_still_has_an_outside() -> None:
    image = _apartment(margin=0, window=False, entrance=False)
    mask = _mask(image)
    room = _component(mask.free, _centre_left(0))
    assert room[_centre_right(0)]
    assert not mask.free[0].any() and not mask.free[:, 0].any()


def test_scale_is_estimated_from_the_wall_thickness() -> None:
    mask = _mask(_apartment(), wall_thickness_m=0.24)
    assert mask.px_per_m == pytest.approx(WALL_PX / 0.24, rel=0.1)
    assert mask.units_per_px == pytest.approx(DEFAULT_UNITS_PER_M / mask.px_per_m)
    assert mask.scale_note.startswith("estimated from") and "0.24 m" in mask.scale_note


def test_given_scale_is_used_as_is() -> None:
    mask = _mask(_apartment(), px_per_m=40.0, units_per_m=32.0)
    assert mask.px_per_m == 40.0
    assert mask.units_per_px == pytest.approx(0.8)
    assert mask.scale_source == "given" and "--px-per-m" in mask.scale_note
    assert not any("scale" in w for w in mask.warnings)


def test_red_marker_gives_the_goal_and_counts_as_floor() -> None:
    image = _apartment()
    ImageDraw.Draw(image).ellipse((290, 130, 300, 140), fill=(230, 20, 20))
    mask = _mask(image)
    assert mask.goal_px is not None
    assert mask.goal_px == pytest.approx((135, 295), abs=1.0)
    assert mask.free[130:141, 290:301].all()
    assert _component(mask.free, _centre_left())[135, 295]


def test_no_marker_no_goal() -> None:
    assert _mask(_apartment()).goal_px is None


def test_rgba_on_transparent_page_and_greyscale_files(tmp_path: Path) -> None:
    # Greyscale loses the warmth that tells cream tile from white paper, so this
    # plan uses fills that stay darker than paper in grey (a known limitation).
    rgb = _apartment(first_fill=(200, 190, 170), second_fill=(170, 170, 170))
    reference = _mask(rgb).free

    rgba = rgb.convert("RGBA")
    alpha = np.where(np.asarray(rgb).min(axis=2) == 255, 0, 255).astype(np.uint8)
    pixels = np.asarray(rgba).copy()
    pixels[..., 3] = alpha
    pixels[alpha == 0, :3] = 0  # transparent black: must become white paper
    Image.fromarray(pixels, "RGBA").save(tmp_path / "plan_rgba.png")
    masked = load_image_plan(tmp_path / "plan_rgba.png")
    assert (masked.free == reference).mean() > 0.99

    grey = rgb.convert("L")
    grey.save(tmp_path / "plan_grey.png")
    greyed = load_plan(tmp_path / "plan_grey.png")
    assert _component(greyed.free, _centre_left())[_centre_right()]
    assert not greyed.free[:40].any()

    grey.convert("P").save(tmp_path / "plan_palette.gif")
    assert load_image_plan(tmp_path / "plan_palette.gif").free.any()


@pytest.mark.parametrize(
    ("colour", "reason"),
    [((0, 0, 0), "all wall"), ((255, 255, 255), "no walls"), ((120, 180, 90), "no walls")],
)
def test_images_without_an_apartment_are_refused(colour: tuple[int, int, int], reason: str) -> None:
    image = np.zeros((100, 120, 3), np.uint8) + np.array(colour, np.uint8)
    with pytest.raises(PlanError, match=reason):
        image_to_mask(image)


def test_walls_without_an_enclosed_room_are_refused() -> None:
    image = Image.new("RGB", (200, 200), "white")
    ImageDraw.Draw(image).line((20, 100, 180, 100), fill=WALL, width=12)
    with pytest.raises(PlanError, match=r"no navigable floor|no enclosed space"):
        _mask(image)


def test_non_image_and_missing_files_are_refused(tmp_path: Path) -> None:
    bogus = tmp_path / "plan.png"
    bogus.write_text("this is not a PNG")
    with pytest.raises(PlanError, match="not a readable image"):
        load_image_plan(bogus)
    truncated = tmp_path / "cut.png"
    _apartment().save(truncated)
    truncated.write_bytes(truncated.read_bytes()[:200])
    with pytest.raises(PlanError):
        load_image_plan(truncated)
    with pytest.raises(PlanError, match="not found"):
        load_image_plan(tmp_path / "missing.png")


def test_too_large_image_is_refused_before_decoding(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "big.png"
    Image.new("1", (8000, 6000)).save(path)  # 48 MP but a tiny file
    with pytest.raises(PlanError, match="too large"):
        load_image_plan(path)
    monkeypatch.setattr(plan_image, "MAX_PIXELS", 1000)
    small = tmp_path / "small.png"
    _apartment().save(small)
    with pytest.raises(PlanError, match="too large"):
        load_image_plan(small)


def test_bad_arrays_are_refused() -> None:
    with pytest.raises(PlanError):
        image_to_mask(np.zeros((50, 50), np.uint8))
    with pytest.raises(PlanError):
        image_to_mask(np.zeros((50, 50, 3), np.float32))


# --- reference plans -------------------------------------------------------------


def _reference_cases() -> list[str]:
    return sorted(p.stem for p in ANNOTATION_DIR.glob("*.json"))


@pytest.mark.parametrize("stem", _reference_cases())
def test_reference_plan_matches_hand_annotation(stem: str) -> None:
    annotation = json.loads((ANNOTATION_DIR / f"{stem}.json").read_text(encoding="utf-8"))
    mask = load_image_plan(reference_path("floorplans", annotation["image"]))
    free = mask.free
    assert free.shape == (800, 800)
    assert mask.goal_px is None
    assert mask.px_per_m is not None and 10 < mask.px_per_m < 100

    for point in annotation["rooms"]:
        assert free[point["row"], point["col"]], f"{stem}: {point['name']} is not free"
    for point in annotation["outside"]:
        assert not free[point["row"], point["col"]], f"{stem}: {point['name']} is free"
    for point in annotation["walls"]:  # partitions must survive the stroke removal
        assert not free[point["row"], point["col"]], f"{stem}: wall {point['name']} is free"

    labels, _ = ndi.label(free)
    room_labels = {int(labels[p["row"], p["col"]]) for p in annotation["rooms"]}
    assert len(room_labels) == 1, f"{stem}: rooms fall into {len(room_labels)} components"
    apartment = labels == room_labels.pop()
    assert not (
        apartment[0].any() or apartment[-1].any() or apartment[:, 0].any() or apartment[:, -1].any()
    )

    rows, cols = zip(*annotation["footprint"])
    rr, cc = polygon(rows, cols, free.shape)
    footprint = np.zeros_like(free)
    footprint[rr, cc] = True
    # Nothing outside is reachable: where the player's centre can be (the floor
    # eroded by its 16-unit radius at this plan's scale) lies inside the footprint.
    player_px = 16 / mask.units_per_px
    reachable = ndi.distance_transform_edt(apartment) > player_px
    assert not (reachable & ~footprint).any(), f"{stem}: player reaches outside the footprint"
    # Pixel-level spill beyond the footprint (floor bumps into bay windows) stays tiny.
    assert (apartment & ~footprint).sum() < 0.001 * apartment.sum(), f"{stem}: floor spills out"
    ratio = apartment.sum() / footprint.sum()
    assert 0.7 <= ratio <= 1.0, f"{stem}: apartment covers {ratio:.0%} of its footprint"


def test_window_of_a_plan_touching_the_border_is_still_outside() -> None:
    mask = _mask(_apartment(margin=0, window=True, entrance=True))
    room = _component(mask.free, _centre_left(0))
    assert room[_centre_right(0)]
    assert not mask.free[: WALL_PX + 2, 160 + 50 : 160 + 111].any()
    assert not mask.free[200 - WALL_PX - 2 :, 50:95].any()
