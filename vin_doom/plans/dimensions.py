"""Scale from the drawing itself: the dimension numbers and room areas a plan prints.

Listing plans carry chains of dimension lines along their sides: a thin line with a
tick at each break and, beside or on each piece, its length in millimetres. Each
number recognised by the OCR (`vin_doom.plans.ocr`) is matched here to the line it
annotates: the nearest thin, straight run of ink parallel to the text, followed from
the text in both directions to the first tick (a short stroke across the line) or the
line's end. ``span px / (mm / 1000)`` is then one estimate of pixels per metre; many
of them (a plan has 10-20) are fitted robustly: the median, the estimates within
`INLIER_TOLERANCE` of it, and their pooled ratio. Room areas (``12.50 m²``) are parsed
too, as a cross-check against the converted floor.

Pure numpy on the image and the recognised texts: testable without any OCR model.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

#: Line ink: darker than this mean grey (JPEG blurs 1 px lines to ~120-180).
LINE_MAX_GREY = 190.0
#: Dimension values (mm) we believe: 0.2 m to 60 m.
MIN_DIMENSION_MM, MAX_DIMENSION_MM = 200, 60_000
#: Room areas (m²) we believe.
MIN_AREA_M2, MAX_AREA_M2 = 0.5, 300.0
#: Estimates within this fraction of the median agree (1 px on a 40 px span is 2.5%).
INLIER_TOLERANCE = 0.05
#: A fit needs this many agreeing spans, and at least this share of all matched spans.
MIN_INLIERS = 2
MIN_INLIER_SHARE = 0.5
#: Gaps (px) tolerated along a line: JPEG drops a pixel here and there.
MAX_GAP_PX = 2
#: Lines are searched this many text heights either side of the number.
SEARCH_TEXT_HEIGHTS = 1.0
#: A tick reaches at least this far (px) across the line on both sides.
TICK_REACH_PX = (2, 4)
#: ... within this many px along the line (slanted ticks).
TICK_HALF_WIDTH_PX = 2

_DIMENSION = re.compile(r"\d{3,5}")
_DOTTED_ZEROS = re.compile(r"\d{1,3}[.,]0{1,2}")
# The unit is optional and often misread ("㎡" as "d", "m²" as "m²2"): one or two
# trailing letters pass, and a stray superscript two.
_AREA = re.compile(r"(\d{1,3}[.,]\d{1,2})\s*(?:m²|m2|㎡|²|平米|平方米|[a-zA-Z]{1,2})?[²2]?")


@dataclass(frozen=True)
class Text:
    """One recognised text: its string, box (col0, row0, col1, row1 in px) and confidence."""

    text: str
    box: tuple[float, float, float, float]
    score: float = 1.0


@dataclass(frozen=True)
class Span:
    """A dimension number and the piece of dimension line it annotates."""

    value_mm: int
    box: tuple[float, float, float, float]
    vertical: bool  # the line runs down the page
    line: float  # row (horizontal line) or column (vertical line) of the line, px
    ends: tuple[float, float]  # the span's ends along the line, px
    inlier: bool = False

    @property
    def length_px(self) -> float:
        return self.ends[1] - self.ends[0]

    @property
    def px_per_m(self) -> float:
        return self.length_px / (self.value_mm / 1000)


@dataclass(frozen=True)
class Area:
    """A printed room area and where it was read."""

    value_m2: float
    box: tuple[float, float, float, float]


@dataclass(frozen=True)
class DrawingScale:
    """What the drawing says about its scale.

    ``px_per_m`` is None when the dimensions give no fit; ``problem`` then says why.
    ``spread`` is the largest relative deviation of an agreeing span from the fit.
    """

    spans: tuple[Span, ...] = ()
    unmatched: tuple[Text, ...] = ()  # numbers read but not on any dimension line
    areas: tuple[Area, ...] = ()
    px_per_m: float | None = None
    spread: float | None = None
    problem: str = "no legible dimension numbers"

    @property
    def inliers(self) -> int:
        return sum(s.inlier for s in self.spans)

    @property
    def printed_area_m2(self) -> float | None:
        return sum(a.value_m2 for a in self.areas) if self.areas else None


def parse_dimension(text: str) -> int | None:
    """Millimetres from a dimension label ("3600", "4688-", "3,600"), or None."""
    cleaned = text.strip().strip("-—–_|~'`.:;").replace(",", "").replace(" ", "")
    if not _DIMENSION.fullmatch(cleaned):
        return None
    value = int(cleaned)
    return value if MIN_DIMENSION_MM <= value <= MAX_DIMENSION_MM else None


def parse_area(text: str) -> float | None:
    """Square metres from a room-area label ("12.50 m²", "4.28m2", "16.75"), or None."""
    # A dot between the number and its unit ("5.69.m²") is a speck of noise.
    cleaned = re.sub(r"(?<=\d)[.,](?=[^\d])", "", text.strip().replace(" ", ""))
    match = _AREA.fullmatch(cleaned)
    if match is None:
        return None
    value = float(match.group(1).replace(",", "."))
    return value if MIN_AREA_M2 <= value <= MAX_AREA_M2 else None


def line_ink(rgb: np.ndarray) -> np.ndarray:
    """Pixels dark enough to be part of a dimension line or tick."""
    return rgb.astype(np.float32).mean(axis=2) < LINE_MAX_GREY


def read_drawing_scale(rgb: np.ndarray, texts: Sequence[Text]) -> DrawingScale:
    """Match the recognised numbers to dimension lines and fit pixels per metre."""
    ink = line_ink(rgb)
    spans, unmatched, areas = [], [], []
    for text in texts:
        value = parse_dimension(text.text)
        if value is not None:
            span = match_span(ink, value, text.box)
            if span is None:
                unmatched.append(text)
            else:
                spans.append(span)
            continue
        area = parse_area(text.text)
        if area is None:
            continue
        # Zeros with a dot inside (monospace faces) read "2000" as "20.00": such a number
        # on a dimension line is a dimension. Only whole numbers: tile joints in a room
        # look like dimension lines too, and "12.34 m²" must stay an area.
        whole = _DOTTED_ZEROS.fullmatch(text.text.strip())
        value = parse_dimension(text.text.replace(".", "").replace(",", "")) if whole else None
        span = match_span(ink, value, text.box) if value is not None else None
        if span is not None:
            spans.append(span)
        else:
            areas.append(Area(area, text.box))
    return fit_scale(spans, unmatched, areas)


def fit_scale(
    spans: Sequence[Span], unmatched: Sequence[Text] = (), areas: Sequence[Area] = ()
) -> DrawingScale:
    """The robust fit: median, inliers within `INLIER_TOLERANCE`, their pooled ratio."""
    base = DrawingScale(spans=tuple(spans), unmatched=tuple(unmatched), areas=tuple(areas))
    if not spans:
        problem = "no dimension numbers on dimension lines" if unmatched else base.problem
        return replace(base, problem=problem)
    estimates = np.array([s.px_per_m for s in spans])
    median = float(np.median(estimates))
    agree = np.abs(estimates / median - 1) <= INLIER_TOLERANCE
    marked = tuple(replace(s, inlier=bool(a)) for s, a in zip(spans, agree))
    base = replace(base, spans=marked)
    count = int(agree.sum())
    if count < MIN_INLIERS or count < MIN_INLIER_SHARE * len(spans):
        return replace(
            base,
            problem=f"dimensions disagree: {count} of {len(spans)} spans agree "
            f"(estimates {estimates.min():.1f}-{estimates.max():.1f} px/m)",
        )
    # Pooled over the agreeing spans: long spans, whose 1 px error matters least, weigh most.
    length = sum(s.length_px for s in marked if s.inlier)
    metres = sum(s.value_mm / 1000 for s in marked if s.inlier)
    fitted = length / metres
    spread = float(np.max(np.abs(estimates[agree] / fitted - 1)))
    return replace(base, px_per_m=fitted, spread=spread, problem="")


def match_span(
    ink: np.ndarray, value_mm: int, box: tuple[float, float, float, float]
) -> Span | None:
    """The dimension line piece the number in ``box`` annotates, or None.

    Horizontal and vertical lines are both tried (side chains often print their
    numbers upright); the line closest to the text's centre wins.
    """
    best: tuple[float, Span] | None = None
    for vertical in (False, True):
        # Work on the transposed image for vertical lines: the same code walks rows.
        image = ink.T if vertical else ink
        c0, r0, c1, r1 = (box[1], box[0], box[3], box[2]) if vertical else box
        found = _along_rows(image, (c0, r0, c1, r1))
        if found is None:
            continue
        offset, row, ends = found
        span = Span(value_mm, box, vertical, row, ends)
        if best is None or offset < best[0]:
            best = (offset, span)
    return None if best is None else best[1]


def _along_rows(
    ink: np.ndarray, box: tuple[float, float, float, float]
) -> tuple[float, float, tuple[float, float]] | None:
    """(distance from the text centre, row, (start, end)) of the best horizontal line."""
    c0, r0, c1, r1 = box
    height = max(r1 - r0, 4.0)
    centre_row = (r0 + r1) / 2
    reach = SEARCH_TEXT_HEIGHTS * height
    rows = range(max(3, int(r0 - reach)), min(ink.shape[0] - 3, int(np.ceil(r1 + reach)) + 1))
    best = None
    for row in rows:
        through_text = r0 <= row <= r1
        ends = _trace(ink, row, c0, c1, through_text)
        if ends is None:
            continue
        offset = abs(row - centre_row)
        if best is None or offset < best[0]:
            best = (offset, float(row), ends)
    return best


def _trace(
    ink: np.ndarray, row: int, c0: float, c1: float, through_text: bool
) -> tuple[float, float] | None:
    """Both ends of the line on ``row`` around the text spanning columns c0..c1.

    A line through the text is interrupted by it, so the walk starts beyond the
    box; a line beside the text starts under its centre. None if either side is
    no thin line.
    """
    centre = (c0 + c1) / 2
    starts = (int(np.floor(c0)) - 1, int(np.ceil(c1)) + 1) if through_text else (centre, centre)
    left = _walk(ink, row, int(starts[0]), -1, skip=through_text)
    right = _walk(ink, row, int(starts[1]), +1, skip=through_text)
    if left is None or right is None:
        return None
    if right - left < 0.5 * (c1 - c0):
        return None  # a fragment, not the line this number annotates
    return left, right


def _walk(ink: np.ndarray, row: int, col: int, step: int, skip: bool) -> float | None:
    """Follow the thin line on ``row`` from ``col`` in direction ``step``; the position of
    the first tick (its centre) or of the line's last pixel. None when there is no line."""
    width = ink.shape[1]
    if skip:
        # Beyond the text's box: a short gap of page before the line resumes.
        for _ in range(4):
            if 0 <= col < width and ink[row, col]:
                break
            col += step
    thin, gap, last = 0, 0, None
    while 0 <= col < width and gap <= MAX_GAP_PX:
        if ink[row, col]:
            gap, last = 0, col
            if _is_tick(ink, row, col):
                # Ink across the line: a tick once the line is established; before
                # that, a fill, a wall or a crossing line, not a dimension line.
                return _tick_centre(ink, row, col, step) if thin >= 2 else None
            thin += _is_thin(ink, row, col)
        else:
            gap += 1
        col += step
    if last is None or thin < 3:
        return None
    return float(last)


def _is_tick(ink: np.ndarray, row: int, col: int) -> bool:
    """A stroke crosses the line at ``col``: ink both above and below it."""
    near, far = TICK_REACH_PX
    c0, c1 = max(0, col - TICK_HALF_WIDTH_PX), col + TICK_HALF_WIDTH_PX + 1
    above = ink[max(0, row - far) : row - near + 1, c0:c1].any(axis=1).all()
    below = ink[row + near : row + far + 1, c0:c1].any(axis=1).all()
    return bool(above and below)


def _is_thin(ink: np.ndarray, row: int, col: int) -> bool:
    """Page two pixels above and below: a line at most 3 px thick."""
    return not ink[max(0, row - 2), col] and not ink[min(ink.shape[0] - 1, row + 2), col]


def _tick_centre(ink: np.ndarray, row: int, col: int, step: int) -> float:
    """The centre of the run of tick positions starting at ``col``."""
    end = col
    while 0 <= end + step < ink.shape[1] and _is_tick(ink, row, end + step):
        end += step
    return (col + end) / 2
