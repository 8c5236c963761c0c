"""The scale from the drawing: dimension numbers matched to their lines, fitted robustly."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import reference_path

from vin_doom.plans.dimensions import (
    Span,
    Text,
    fit_scale,
    match_span,
    parse_area,
    parse_dimension,
    read_drawing_scale,
)
from vin_doom.plans.generator import generate_plan
from vin_doom.plans.image import image_to_mask, load_image_plan
from vin_doom.plans.plan import PlanError

ANNOTATIONS = Path(__file__).resolve().parent / "data" / "reference_annotations"


def test_dimension_labels_parse_to_millimetres():
    assert parse_dimension("3600") == 3600
    assert parse_dimension("4688-") == 4688  # OCR picks up the line beside the number
    assert parse_dimension("—959") == 959
    assert parse_dimension("3,600") == 3600
    for text in ("12.50", "Kitchen", "36", "999999", "12a4", "120"):
        assert parse_dimension(text) is None, text


def test_area_labels_parse_to_square_metres():
    assert parse_area("11.07 m²") == 11.07
    assert parse_area("4.28m2") == 4.28
    assert parse_area("16.75") == 16.75
    assert parse_area("6.10²") == 6.10
    assert parse_area("5,25㎡") == 5.25
    assert parse_area("17.62d") == 17.62  # "㎡" misread
    assert parse_area("23.27 m²2") == 23.27
    assert parse_area("5.69.m²") == 5.69
    for text in ("3600", "Bedroom", "0.10 m²", "999.5"):
        assert parse_area(text) is None, text


def _page(shape=(200, 400)) -> np.ndarray:
    return np.zeros(shape, bool)


def _chain(ink: np.ndarray, row: int, ticks: list[int], reach: int = 5) -> None:
    """A horizontal dimension line on ``row`` with a tick at each of ``ticks``."""
    ink[row, ticks[0] : ticks[-1] + 1] = True
    for col in ticks:
        ink[row - reach : row + reach + 1, col] = True


def test_a_number_above_its_line_spans_tick_to_tick():
    ink = _page()
    _chain(ink, 100, [50, 170, 330])
    span = match_span(ink, 3000, (95, 80, 125, 94))  # text above the first piece
    assert span is not None and not span.vertical
    assert span.line == 100 and span.ends == (50, 170)
    assert span.px_per_m == pytest.approx(40.0)


def test_a_number_on_its_line_is_skipped_over_and_thick_ticks_give_their_centre():
    ink = _page()
    _chain(ink, 100, [50, 330])
    ink[95:106, 329:332] = True  # a 3 px tick: its centre is the end
    ink[92:109, 180:200] = False  # the number's white background interrupts the line
    span = match_span(ink, 7000, (180, 92, 200, 108))
    assert span is not None and span.ends == (50, 330)


def test_vertical_lines_are_found_through_the_transposed_image():
    ink = np.zeros((400, 200), bool)  # a tall page
    _chain(ink.T, 60, [40, 300])  # a vertical line at column 60, rows 40..300
    span = match_span(ink, 6500, (45, 160, 75, 174))  # upright text centred on the line
    assert span is not None and span.vertical and span.line == 60
    assert span.ends == (40, 300)


def test_no_line_near_a_number_no_span():
    ink = _page()
    ink[30:60, 30:60] = True  # a filled room, not a thin line
    assert match_span(ink, 3000, (100, 90, 130, 104)) is None
    assert match_span(ink, 3000, (35, 40, 55, 50)) is None


def _span(value_mm: int, length_px: float) -> Span:
    return Span(value_mm, (0, 0, 1, 1), False, 0.0, (0.0, length_px))


def test_fit_rejects_outliers_and_pools_the_agreeing_spans():
    spans = [_span(3000, 150), _span(4000, 201), _span(1000, 49), _span(2000, 400)]
    scale = fit_scale(spans)
    assert scale.px_per_m == pytest.approx(400 / 8.0)
    assert [s.inlier for s in scale.spans] == [True, True, True, False]
    assert scale.inliers == 3 and scale.spread == pytest.approx(0.02)


def test_contradictory_or_too_few_dimensions_give_no_scale():
    contradictory = fit_scale([_span(3000, 150), _span(3000, 300), _span(3000, 90)])
    assert contradictory.px_per_m is None and "disagree" in contradictory.problem
    lonely = fit_scale([_span(3000, 150)])
    assert lonely.px_per_m is None and "1 of 1" in lonely.problem
    unmatched = fit_scale([], unmatched=[Text("3000", (0, 0, 1, 1))])
    assert unmatched.px_per_m is None and "dimension lines" in unmatched.problem
    assert fit_scale([]).problem == "no legible dimension numbers"


def test_texts_become_spans_areas_and_unmatched_numbers():
    rgb = np.full((200, 400, 3), 255, np.uint8)
    ink = np.zeros((200, 400), bool)
    _chain(ink, 100, [50, 170, 330])
    rgb[ink] = 90
    texts = [
        Text("3000", (95, 80, 125, 94)),
        Text("40.00", (235, 80, 265, 94)),  # "4000" in a face whose zeros hold a dot
        Text("12.50 m²", (100, 20, 160, 34)),
        Text("2500", (300, 150, 330, 164)),  # nowhere near a line
        Text("Kitchen", (10, 10, 60, 24)),
    ]
    scale = read_drawing_scale(rgb, texts)
    assert scale.px_per_m == pytest.approx(40.0)
    assert [s.value_mm for s in scale.spans] == [3000, 4000]
    assert [t.text for t in scale.unmatched] == ["2500"]
    assert scale.printed_area_m2 == 12.5


# --- the whole converter: which source sets the scale --------------------------------


def test_without_dimensions_the_walls_set_the_scale_and_say_so():
    plan = generate_plan(2, 3)
    mask = image_to_mask(np.asarray(plan.image), texts=())
    assert mask.scale_source == "walls"
    assert any("no legible dimension numbers" in w and "wall" in w for w in mask.warnings)
    assert mask.px_per_m == pytest.approx(plan.px_per_m, rel=0.1)


def test_without_dimensions_printed_areas_set_the_scale():
    plan = generate_plan(2, 3)
    rgb = np.asarray(plan.image)
    truth_m2 = plan.free.sum() / plan.px_per_m**2
    mask = image_to_mask(rgb, texts=[Text(f"{truth_m2:.2f} m²", (0, 0, 1, 1))])
    assert mask.scale_source == "areas"
    assert mask.px_per_m == pytest.approx(plan.px_per_m, rel=0.05)
    assert any("printed room areas" in w for w in mask.warnings)


def test_contradictory_dimensions_fall_back_with_a_warning():
    plan = generate_plan(1, 0)
    rgb = np.asarray(plan.image)
    # Real texts with every number replaced by a random one: they cannot agree.
    rng = np.random.default_rng(0)
    from vin_doom.plans.ocr import read_texts

    texts = [
        Text(str(int(rng.integers(500, 9000))), t.box) if t.text.isdigit() else t
        for t in read_texts(rgb)
    ]
    mask = image_to_mask(rgb, texts=texts)
    assert mask.scale_source in ("areas", "walls")
    assert any("dimensions disagree" in w for w in mask.warnings)


def test_absurd_scales_are_errors():
    rgb = np.asarray(generate_plan(1, 0).image)
    with pytest.raises(PlanError, match=r"implausible scale.*check --px-per-m"):
        image_to_mask(rgb, px_per_m=0.2)  # a 3 km apartment
    with pytest.raises(PlanError, match="implausible scale"):
        image_to_mask(rgb, px_per_m=400.0)  # about 1 m² of floor


def test_dimensions_that_make_a_doll_s_house_are_an_error():
    rgb = np.asarray(generate_plan(1, 0).image)
    from vin_doom.plans.ocr import read_texts

    # Every number a tenth of what is printed: a consistent scale 10x too large.
    texts = [
        Text(str(int(t.text) // 10), t.box) if t.text.isdigit() else t for t in read_texts(rgb)
    ]
    with pytest.raises(
        PlanError, match=r"implausible scale .* \(from dimensions\).*pass --px-per-m"
    ):
        image_to_mask(rgb, texts=texts)


def test_dimensions_and_areas_that_disagree_give_a_warning():
    plan = generate_plan(1, 0)
    rgb = np.asarray(plan.image)
    from vin_doom.plans.ocr import read_texts

    texts = [
        Text("99.00 m²", t.box) if "m" in t.text and "." in t.text else t for t in read_texts(rgb)
    ]
    mask = image_to_mask(rgb, texts=texts)
    assert mask.scale_source == "dimensions"
    assert mask.px_per_m == pytest.approx(plan.px_per_m, rel=0.03)
    assert any("scale sources disagree" in w for w in mask.warnings)


# --- the four reference JPEGs: truth from their own overall dimension lines ----------


@pytest.mark.parametrize("stem", sorted(p.stem for p in ANNOTATIONS.glob("*.json")))
def test_reference_plan_scale_is_read_from_its_dimensions(stem):
    annotation = json.loads((ANNOTATIONS / f"{stem}.json").read_text(encoding="utf-8"))
    mask = load_image_plan(reference_path("floorplans", annotation["image"]))
    dims = annotation["overall_dimensions"]
    truth = sum(d["to_px"] - d["from_px"] for d in dims) / sum(d["mm"] / 1000 for d in dims)
    assert mask.scale_source == "dimensions"
    assert mask.px_per_m == pytest.approx(truth, rel=0.03)
    printed = mask.evidence.drawing.printed_area_m2
    assert printed is not None
    assert mask.evidence.navigable_m2 == pytest.approx(printed, rel=0.15)
