"""Procedural apartment floor-plan images with exact ground truth.

The paper's 80 plans are real-estate listings we may not ship, so the project
ships generated ones instead. They are drawn the way those listings are drawn
(thick grey walls, textured room fills, door arcs, window strips, bay windows,
room names with areas, millimetre dimension lines) so that they exercise the
same raster converter as real plans, and each comes with the navigable-floor
mask a perfect converter would output.

Layout: the bounding rectangle is split recursively (a treemap over room
target areas, optionally with a corridor strip), corner or edge rooms are
shrunk to make L-shapes and recesses, a balcony may protrude, and doors are
placed on shared walls along a minimum-cost spanning tree grown from the
living room, so every room is reachable. Geometry is kept in integer
centimetres so shared edges stay identical after scaling to pixels.

Everything is driven by ``numpy.random.default_rng(seed)``: the same
``(bedrooms, seed, size_px)`` always gives the same pixels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from itertools import pairwise
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

# --- apartment programme --------------------------------------------------
#: Footprint (bounding rectangle) area range in m² per bedroom count.
AREA_RANGE_M2 = {1: (48.0, 62.0), 2: (60.0, 80.0), 3: (80.0, 104.0), 4: (100.0, 128.0)}
#: Main footprint side limits (m); a balcony may add up to BALCONY_DEPTH_M.
MIN_WIDTH_M, MAX_SIDE_M, MIN_HEIGHT_M = 7.0, 13.0, 5.5
#: Probability of a corridor strip, per bedroom count.
CORRIDOR_P = {1: 0.15, 2: 0.45, 3: 0.7, 4: 0.85}
#: Probability of a second bathroom, per bedroom count.
SECOND_BATH_P = {1: 0.0, 2: 0.4, 3: 0.8, 4: 1.0}
BALCONY_P = 0.5
#: Share of layouts built from the living-strip pattern rather than a free treemap.
ZONES_P = 0.5
NOTCH_P = 0.7
CORRIDOR_WIDTH_M = (1.2, 1.5)
BALCONY_DEPTH_M = (1.2, 1.6)
#: Smallest room side (m) and largest aspect ratio per kind.
MIN_SIDE_M = {
    "any": 1.5,
    "living": 3.2,
    "bedroom": 2.6,
    "kitchen": 1.8,
    "bath": 1.5,
    "corridor": 1.2,
    "balcony": 1.2,
}
MAX_ASPECT = {
    "any": 2.6,
    "living": 2.6,
    "bedroom": 2.0,
    "kitchen": 2.4,
    "bath": 2.2,
    "corridor": 99.0,
    "balcony": 4.0,
}
MAX_AREA_M2 = {"bath": 8.0, "kitchen": 14.0}
MAX_LAYOUT_TRIES = 400
TREEMAP_TRIES = 30
LABEL_TRIES = 40

# --- walls and openings (metres) ----------------------------------------------
EXTERIOR_WALL_M = 0.24
INTERIOR_WALLS_M = (0.12, 0.24)
#: Thinnest wall a style draws: thinner ones are a few pixels, as thin as text strokes.
MIN_DRAWN_WALL_M = 0.1
BALCONY_WALL_M = 0.12
DOOR_WIDTH_M = (0.8, 0.9)
ENTRANCE_WIDTH_M = (0.9, 1.0)
#: Clearance between an opening and the end of its wall segment (m): keeps the
#: perpendicular wall (half thickness <= 0.12 m) out of the opening.
OPENING_MARGIN_M = 0.2
#: Interior doors keep this far (cm) from the entrance door's swing.
ENTRANCE_SWING_MARGIN_CM = 30
MIN_WINDOW_M = 0.6
#: Chance that an exterior wall gets a window, and the window's width range (m), per room kind.
WINDOW_P = {
    "living": 0.95,
    "bedroom": 0.9,
    "kitchen": 0.75,
    "bath": 0.5,
    "corridor": 0.15,
    "balcony": 0.9,
}
WINDOW_WIDTH_M = {
    "living": (1.5, 3.0),
    "bedroom": (1.2, 2.1),
    "kitchen": (0.9, 1.5),
    "bath": (0.6, 0.9),
    "corridor": (0.8, 1.2),
    "balcony": (1.5, 4.0),
}

# --- drawing ---------------------------------------------------------------------
PX_PER_M_RANGE = (40.0, 55.0)
FILL_FRACTION = (0.62, 0.74)
#: The drawing (footprint + balcony + bay windows) fits in this many pixels, so
#: the dimension lines fit in the margin.
MAX_EXTENT_PX = 590
WHITE = (255, 255, 255)
WALL_GREY_RANGE = (90, 110)
THIN_LINE = (120, 120, 120)
DOOR_LINE = (105, 105, 105)
DOOR_SWING_FILL = (250, 250, 248)
WINDOW_LINE = (130, 130, 132)
THRESHOLD_LINE = (200, 200, 200)
BAY_OUTLINE = (150, 150, 150)
BAY_SEAT = (228, 228, 228)
TEXT = (35, 35, 35)
DIM_LINE = (95, 95, 95)
DIM_TEXT = (70, 70, 70)
DIM_OFFSETS_PX = (32, 68)  # segment line, overall line: distance beyond the drawing
TICK_PX = 5
LABEL_FONT_PX, AREA_FONT_PX, DIM_FONT_PX, SUP_FONT_PX = 13, 12, 11, 8

#: Floor fills: (base colour, line colour, pattern, pattern pitch in m).
FILLS = {
    "living": ((245, 240, 228), (232, 225, 210), "tile", 0.8),
    "corridor": ((245, 240, 228), (232, 225, 210), "tile", 0.8),
    "bedroom": ((200, 158, 108), (184, 142, 94), "wood", 0.18),
    "bath": ((172, 168, 157), (152, 148, 138), "tile", 0.3),
    "kitchen": ((132, 125, 118), (114, 108, 102), "tile", 0.4),
    "balcony": ((222, 210, 187), (205, 192, 168), "tile", 0.4),
}
NAMES = {
    "living": ("Living / Dining", "Living", "Liv."),
    "corridor": ("Corridor", "Hall", ""),
    "kitchen": ("Kitchen", "Kit.", ""),
    "bath": ("Bathroom", "Bath", "WC"),
    "balcony": ("Balcony", "Balc.", ""),
    "master": ("Master Bedroom", "Master Bed", "Bed 1"),
}
#: Rooms every other room should open onto (see `_door_tree`).
PUBLIC_KINDS = ("living", "corridor")


@dataclass(frozen=True)
class Room:
    """One room: ``rect`` is (col0, row0, col1, row1) in pixels, end-exclusive,
    measured on wall centre lines (the interior is smaller by half a wall)."""

    name: str
    kind: str
    rect: tuple[int, int, int, int]

    @property
    def centre(self) -> tuple[int, int]:
        """(row, col) of the rectangle centre (always on the floor)."""
        c0, r0, c1, r1 = self.rect
        return (r0 + r1) // 2, (c0 + c1) // 2


@dataclass(frozen=True)
class Door:
    """An opening in a wall: ``rect`` (col0, row0, col1, row1) is the cut through
    the wall in pixels; ``width_px`` its clear width along the wall. ``rooms``
    are indices into `GeneratedPlan.rooms` (one index for the entrance)."""

    rooms: tuple[int, ...]
    rect: tuple[int, int, int, int]
    width_px: int
    sliding: bool = False


@dataclass(frozen=True)
class GeneratedPlan:
    """A drawn plan and the mask a perfect converter would produce from it."""

    image: Image.Image
    free: np.ndarray
    px_per_m: float
    rooms: tuple[Room, ...]
    doors: tuple[Door, ...] = ()
    entrance: Door | None = None


@dataclass(frozen=True)
class DrawingStyle:
    """How a plan is drawn, independent of its layout and scale: the same seed in two
    styles gives the same apartment at the same pixels per metre.

    ``interior_wall_m`` None keeps the layout's partition thicknesses, scaled with the
    outer walls (never under 0.1 m). ``font`` is a TrueType file (None: Pillow's own).
    """

    exterior_wall_m: float = EXTERIOR_WALL_M
    interior_wall_m: float | None = None
    font: str | None = None
    dim_font_px: int = DIM_FONT_PX
    label_font_px: int = LABEL_FONT_PX
    area_font_px: int = AREA_FONT_PX
    areas: bool = True
    dimensions: bool = True


#: Faces a varied plan is drawn in: Pillow's own and the DejaVu faces matplotlib ships.
FONT_FACES = (None, "DejaVuSans.ttf", "DejaVuSerif.ttf", "DejaVuSansMono.ttf")


def font_path(face: str | None) -> str | None:
    """The file of one of `FONT_FACES` (None stays Pillow's default font)."""
    if face is None:
        return None
    import matplotlib  # a dependency already; its fonts are the same on every machine

    return str(Path(matplotlib.get_data_path()) / "fonts" / "ttf" / face)


def varied_style(seed: int) -> DrawingStyle:
    """A drawing style drawn from ``seed``: wall thickness 0.1-0.3 m, four faces, several
    text sizes, room areas printed or not, now and then no dimensions at all."""
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFFFFFFFFFF, 7])
    return DrawingStyle(
        exterior_wall_m=float(rng.choice([0.1, 0.16, 0.24, 0.3])),
        font=font_path(FONT_FACES[int(rng.integers(len(FONT_FACES)))]),
        dim_font_px=int(rng.integers(10, 17)),
        label_font_px=int(rng.integers(12, 16)),
        area_font_px=int(rng.integers(11, 15)),
        areas=bool(rng.random() < 0.7),
        dimensions=bool(rng.random() < 0.9),
    )


# ----------------------------------------------------------------------------
# Layout in integer centimetres
# ----------------------------------------------------------------------------
Rect = tuple[int, int, int, int]  # x0, y0, x1, y1 in cm (y down)


class _Reject(Exception):
    """This random layout is unusable; draw another."""


@dataclass
class _Seg:
    """A wall piece on a room edge. ``vertical``: line x = ``pos``, spanning
    y in [a, b); else line y = ``pos`` spanning x in [a, b). ``normal`` is the
    outward direction (+1/-1) from room ``room``."""

    room: int
    vertical: bool
    pos: int
    a: int
    b: int
    normal: int
    other: int | None  # neighbour room index, None = exterior


def _snap(value_cm: float, step: int = 5) -> int:
    return int(round(value_cm / step) * step)


def _aspect(r: Rect) -> float:
    w, h = r[2] - r[0], r[3] - r[1]
    return max(w, h) / max(1, min(w, h))


def _treemap(
    rect: Rect,
    items: list[tuple[str, float]],
    rng: np.random.Generator,
    corridor: list[bool],
    out: list[tuple[str, Rect]],
) -> None:
    """Split ``rect`` into one rectangle per item, areas proportional to weights.

    Picks the split index and axis giving the squarest children (with noise),
    so rooms look like rooms. ``corridor[0]`` asks for one corridor strip at
    the first split where both sides are big enough; it is then cleared.
    """
    if len(items) == 1:
        out.append((items[0][0], rect))
        return
    x0, y0, x1, y1 = rect
    total = sum(w for _, w in items)
    best = None
    for i in range(1, len(items)):
        frac = sum(w for _, w in items[:i]) / total
        for vertical_cut in (True, False):
            if vertical_cut:
                cut = x0 + (x1 - x0) * frac
                a, b = (x0, y0, cut, y1), (cut, y0, x1, y1)
            else:
                cut = y0 + (y1 - y0) * frac
                a, b = (x0, y0, x1, cut), (x0, cut, x1, y1)
            # A group of n rooms in a strip of aspect A can at best be cut
            # into rooms of aspect ~A/n; a single room keeps its own aspect.
            score = max(
                _aspect(a) / (1 if i == 1 else 0.7 * i),
                _aspect(b) / (1 if i == len(items) - 1 else 0.7 * (len(items) - i)),
                1.0,
            )
            score *= rng.uniform(1.0, 1.6)
            if best is None or score < best[0]:
                best = (score, i, vertical_cut, frac)
    _, i, vertical_cut, frac = best
    lo, hi = (x0, x1) if vertical_cut else (y0, y1)
    span_along = (y1 - y0) if vertical_cut else (x1 - x0)
    strip = 0
    if corridor[0] and len(items) >= 3 and span_along >= 350:
        strip = _snap(rng.uniform(*CORRIDOR_WIDTH_M) * 100)
        corridor[0] = False
    usable = hi - lo - strip
    cut = lo + _snap(usable * frac)
    if vertical_cut:
        first, second = (x0, y0, cut, y1), (cut + strip, y0, x1, y1)
        if strip:
            out.append(("corridor", (cut, y0, cut + strip, y1)))
    else:
        first, second = (x0, y0, x1, cut), (x0, cut + strip, x1, y1)
        if strip:
            out.append(("corridor", (x0, cut, x1, cut + strip)))
    _treemap(first, items[:i], rng, corridor, out)
    _treemap(second, items[i:], rng, corridor, out)


def _split_along(
    rect: Rect, items: list[tuple[str, float]], vertical_cuts: bool, out: list[tuple[str, Rect]]
) -> None:
    """Cut ``rect`` into a single row (``vertical_cuts``) or column of rooms."""
    x0, y0, x1, y1 = rect
    lo, hi = (x0, x1) if vertical_cuts else (y0, y1)
    total = sum(w for _, w in items)
    acc, prev = 0.0, lo
    for k, (label, w) in enumerate(items):
        acc += w
        cut = hi if k == len(items) - 1 else lo + _snap((hi - lo) * acc / total)
        out.append((label, (prev, y0, cut, y1) if vertical_cuts else (x0, prev, x1, cut)))
        prev = cut


def _zones(
    width: int, height: int, bedrooms: int, rng: np.random.Generator, out: list[tuple[str, Rect]]
) -> None:
    """The common apartment pattern: a living strip along the long side and the
    other rooms either in one row opening onto it, or on both sides of a
    corridor that starts at the living room. Built in a frame where the living
    strip is on top and spans x; transposed/flipped at random afterwards."""
    transpose = width < height
    w, h = (height, width) if transpose else (width, height)
    living_d = _snap(h * rng.uniform(0.38, 0.52))
    private = [(lab, wt) for lab, wt in _programme(bedrooms, rng) if lab != "living"]
    placed: list[tuple[str, Rect]] = []
    min_row = sum(MIN_SIDE_M[_kind(lab)] + 0.3 for lab, _ in private) * 100
    if min_row <= w and rng.random() < (0.9 if bedrooms <= 2 else 0.5):
        placed.append(("living", (0, 0, w, living_d)))
        _split_along((0, living_d, w, h), private, True, placed)
    else:
        service = [it for it in private if it[0] == "kitchen"]
        rest = [it for it in private if it[0] != "kitchen"]
        kit_w = _snap(rng.uniform(2.2, 3.0) * 100)
        spine_w = _snap(rng.uniform(*CORRIDOR_WIDTH_M) * 100)
        if rng.random() < 0.5:
            placed += [
                (service[0][0], (0, 0, kit_w, living_d)),
                ("living", (kit_w, 0, w, living_d)),
            ]
            liv0, liv1 = kit_w, w
        else:
            placed += [
                ("living", (0, 0, w - kit_w, living_d)),
                (service[0][0], (w - kit_w, 0, w, living_d)),
            ]
            liv0, liv1 = 0, w - kit_w
        n_a = (len(rest) + int(rng.integers(0, 2))) // 2
        a_items, b_items = rest[:n_a], rest[n_a:]
        if not a_items or not b_items:
            a_items, b_items = rest[:1], rest[1:]
        frac = sum(x for _, x in a_items) / sum(x for _, x in rest)
        spine_x = _snap((w - spine_w) * frac * rng.uniform(0.9, 1.1))
        spine_x = int(np.clip(spine_x, liv0 + 20, liv1 - spine_w - 20))
        placed.append(("corridor", (spine_x, living_d, spine_x + spine_w, h)))
        _split_along((0, living_d, spine_x, h), a_items, False, placed)
        _split_along((spine_x + spine_w, living_d, w, h), b_items, False, placed)
    flip_x, flip_y = rng.random() < 0.5, rng.random() < 0.5
    for lab, (x0, y0, x1, y1) in placed:
        if flip_x:
            x0, x1 = w - x1, w - x0
        if flip_y:
            y0, y1 = h - y1, h - y0
        out.append((lab, (y0, x0, y1, x1) if transpose else (x0, y0, x1, y1)))


def _room_ok(label: str, r: Rect) -> bool:
    """Big enough to furnish and not a sliver."""
    kind = _kind(label)
    area_m2 = (r[2] - r[0]) * (r[3] - r[1]) / 1e4
    return (
        min(r[2] - r[0], r[3] - r[1]) >= MIN_SIDE_M[kind] * 100
        and _aspect(r) <= MAX_ASPECT[kind]
        and area_m2 <= MAX_AREA_M2.get(kind, 1e9)
    )


def _usable_walls(segs: list[_Seg]) -> dict[tuple[int, int], list[_Seg]]:
    """Shared wall pieces long enough for a door, by room pair (low, high)."""
    usable: dict[tuple[int, int], list[_Seg]] = {}
    min_len = int((DOOR_WIDTH_M[0] + 2 * OPENING_MARGIN_M) * 100)
    for s in segs:
        if s.other is not None and s.room < s.other and s.b - s.a >= min_len:
            usable.setdefault((s.room, s.other), []).append(s)
    return usable


def _door_tree(
    kinds: list[str], usable: dict[tuple[int, int], list[_Seg]], rng: np.random.Generator
) -> list[tuple[int, int]] | None:
    """Doors as a minimum-cost spanning tree grown from the living room (Prim),
    or None when the rooms cannot all be reached the way real apartments are:
    every room opens onto the living room or corridor, except that a bathroom
    may be reached through a bedroom (en suite), and at least one bathroom is
    reachable without crossing a bedroom."""
    living = kinds.index("living")
    parent: dict[int, int | None] = {living: None}
    edges: list[tuple[int, int]] = []
    jitter = {k: rng.uniform(0, 0.3) for k in sorted(usable)}
    while len(parent) < len(kinds):
        best = None
        for a, b in sorted(usable):
            if (a in parent) != (b in parent):
                cost = _door_cost(kinds[a], kinds[b]) + jitter[(a, b)]
                if best is None or cost < best[0]:
                    best = (cost, a, b)
        if best is None:
            return None
        _, a, b = best
        child, par = (b, a) if a in parent else (a, b)
        parent[child] = par
        edges.append((a, b))
    public_bath = False
    for v, u in parent.items():
        if u is None or kinds[u] in PUBLIC_KINDS:
            public_bath |= kinds[v] == "bath"
        elif not (
            kinds[u] == "bedroom" and kinds[v] == "bath" and kinds[parent[u]] in PUBLIC_KINDS
        ):
            return None
    return edges if public_bath else None


def _programme(bedrooms: int, rng: np.random.Generator) -> list[tuple[str, float]]:
    """Rooms and target-area weights, ordered so related rooms stay together."""
    living = [("living", rng.uniform(2.6, 3.6))]
    service = [("kitchen", rng.uniform(0.6, 0.85)), ("bath", rng.uniform(0.4, 0.55))]
    rng.shuffle(service)
    private = [("master", rng.uniform(1.4, 1.8))]
    private += [("bedroom", rng.uniform(1.0, 1.35)) for _ in range(bedrooms - 1)]
    rng.shuffle(private)
    if rng.random() < SECOND_BATH_P[bedrooms]:
        private.insert(int(rng.integers(0, len(private) + 1)), ("bath", rng.uniform(0.35, 0.5)))
    blocks = [living, service, private]
    order = rng.permutation(3)
    if rng.random() < 0.5:  # service rooms often sit between living and bedrooms
        order = rng.permutation([0, 2])
        order = [order[0], 1, order[1]]
    return [item for k in order for item in blocks[k]]


def _kind(label: str) -> str:
    return "bedroom" if label == "master" else label


def _segments(rects: list[Rect]) -> list[_Seg]:
    """Cut every room edge into pieces shared with one neighbour or exterior."""
    segs: list[_Seg] = []
    for i, (x0, y0, x1, y1) in enumerate(rects):
        for vertical, pos, a, b, normal in (
            (True, x0, y0, y1, -1),
            (True, x1, y0, y1, 1),
            (False, y0, x0, x1, -1),
            (False, y1, x0, x1, 1),
        ):
            pieces: list[tuple[int, int, int | None]] = []
            for j, (u0, v0, u1, v1) in enumerate(rects):
                if j == i:
                    continue
                if vertical:
                    touching = (u0 == pos) if normal > 0 else (u1 == pos)
                    lo, hi = max(a, v0), min(b, v1)
                else:
                    touching = (v0 == pos) if normal > 0 else (v1 == pos)
                    lo, hi = max(a, u0), min(b, u1)
                if touching and hi > lo:
                    pieces.append((lo, hi, j))
            pieces.sort()
            cursor = a
            for lo, hi, j in pieces:
                if lo > cursor:
                    segs.append(_Seg(i, vertical, pos, cursor, lo, normal, None))
                segs.append(_Seg(i, vertical, pos, lo, hi, normal, j))
                cursor = hi
            if cursor < b:
                segs.append(_Seg(i, vertical, pos, cursor, b, normal, None))
    return segs


def _overlaps(r: Rect, others: list[Rect], gap: int = 0) -> bool:
    return any(
        r[0] < o[2] + gap and o[0] < r[2] + gap and r[1] < o[3] + gap and o[1] < r[3] + gap
        for o in others
    )


def _door_cost(ka: str, kb: str) -> float:
    """Door-graph edge cost: low = a plausible door (from living or corridor),
    high = tolerated only when nothing else connects."""
    pair = {ka, kb}
    if pair == {"living", "corridor"}:
        return 0.5
    if "balcony" in pair:
        return 1.0 if pair & set(PUBLIC_KINDS) else 2.5
    if pair & set(PUBLIC_KINDS):
        return 1.0
    if pair == {"bedroom", "bath"}:
        return 3.0
    return 8.0


@dataclass
class _Layout:
    labels: list[str]
    rects: list[Rect]
    segs: list[_Seg]
    thickness: dict[tuple[int, int], float]
    doors: list[tuple[int, int, _Seg, int, int, bool]]  # a, b, seg, start, end, sliding
    entrance: tuple[_Seg, int, int]
    windows: list[tuple[_Seg, int, int, Rect | None]]  # seg, start, end, bay window box
    style: DrawingStyle = field(default_factory=DrawingStyle)

    @property
    def exterior_m(self) -> float:
        return self.style.exterior_wall_m

    def styled(self, style: DrawingStyle) -> _Layout:
        """This layout drawn in ``style``: wall thicknesses follow its outer walls."""
        factor = style.exterior_wall_m / EXTERIOR_WALL_M
        thickness = {}
        for key, metres in self.thickness.items():
            if metres == EXTERIOR_WALL_M:  # a balcony's wall is an outer wall
                thickness[key] = style.exterior_wall_m
            elif style.interior_wall_m is not None:
                thickness[key] = style.interior_wall_m
            else:
                thickness[key] = max(MIN_DRAWN_WALL_M, metres * factor)
        return _Layout(
            self.labels,
            self.rects,
            self.segs,
            thickness,
            self.doors,
            self.entrance,
            self.windows,
            style,
        )


def _place_opening(
    seg: _Seg, width: int, rng: np.random.Generator, taken: list[tuple[int, int]] = ()
) -> tuple[int, int] | None:
    """A [start, end) interval of ``width`` cm on ``seg``, clear of its ends and
    of ``taken``; usually near one end, as real doors are."""
    margin = int(OPENING_MARGIN_M * 100)
    lo, hi = seg.a + margin, seg.b - margin - width
    if hi < lo:
        return None
    for _ in range(8):
        r = rng.random()
        if r < 0.35:
            start = lo + int(rng.integers(0, min(30, hi - lo) + 1))
        elif r < 0.7:
            start = hi - int(rng.integers(0, min(30, hi - lo) + 1))
        else:
            start = int(rng.integers(lo, hi + 1))
        if all(start + width + 10 <= t0 or start >= t1 + 10 for t0, t1 in taken):
            return start, start + width
    return None


def _opening_box(seg: _Seg, start: int, end: int, depth: int) -> Rect:
    """(x0, y0, x1, y1) in cm of an opening plus ``depth`` into its room."""
    inward = -seg.normal
    lo, hi = sorted((seg.pos, seg.pos + inward * depth))
    return (lo, start, hi, end) if seg.vertical else (start, lo, end, hi)


def _swing_blocks(ent: _Seg, e0: int, e1: int, door: _Seg, d0: int, d1: int) -> bool:
    """True when a door opening lies in the entrance door's swing (plus a margin):
    the two doors would clash, and no architect draws that."""
    swing = _opening_box(ent, e0, e1, (e1 - e0) + ENTRANCE_SWING_MARGIN_CM)
    x0, y0, x1, y1 = swing
    grown = (
        x0 - ENTRANCE_SWING_MARGIN_CM,
        y0 - ENTRANCE_SWING_MARGIN_CM,
        x1 + ENTRANCE_SWING_MARGIN_CM,
        y1 + ENTRANCE_SWING_MARGIN_CM,
    )
    if door.vertical:
        box = (door.pos - 20, d0, door.pos + 20, d1)
    else:
        box = (d0, door.pos - 20, d1, door.pos + 20)
    return not (
        box[2] <= grown[0] or grown[2] <= box[0] or box[3] <= grown[1] or grown[3] <= box[1]
    )


def _layout(bedrooms: int, rng: np.random.Generator) -> _Layout:
    """One random apartment; raises `_Reject` when the draw is unusable."""
    width, height = _footprint(bedrooms, rng)
    labels, rects = _room_rects(bedrooms, width, height, rng)
    if rng.random() < NOTCH_P:
        _notch(labels, rects, width, height, rng)
    labels, edges = _assign_kinds(labels, rects, rng)
    if rng.random() < BALCONY_P:
        _add_balcony(labels, rects, edges, rng)
    segs = _segments(rects)
    kinds = [_kind(lab) for lab in labels]
    thickness = _wall_thickness(segs, kinds, rng)
    doors = _doors(edges, _usable_walls(segs), kinds, rng)
    ent_seg, ent_span = _entrance(segs, kinds, doors, rng)
    windows = _windows(segs, kinds, rects, ent_seg, ent_span, rng)
    return _Layout(labels, rects, segs, thickness, doors, (ent_seg, *ent_span), windows)


def _footprint(bedrooms: int, rng: np.random.Generator) -> tuple[int, int]:
    """(width, height) in cm of the bounding rectangle, within the side limits."""
    area = rng.uniform(*AREA_RANGE_M2[bedrooms]) * 1e4
    ratio = rng.uniform(0.75, 1.45)
    width = _snap(min(MAX_SIDE_M * 100, max(MIN_WIDTH_M * 100, math.sqrt(area * ratio))))
    height = _snap(min(MAX_SIDE_M * 100, max(MIN_HEIGHT_M * 100, area / width)))
    return width, height


def _room_rects(
    bedrooms: int, width: int, height: int, rng: np.random.Generator
) -> tuple[list[str], list[Rect]]:
    """Labels and rectangles of a split of the footprint whose rooms are all room-like."""
    want_corridor = rng.random() < CORRIDOR_P[bedrooms]
    for _ in range(TREEMAP_TRIES):
        items = _programme(bedrooms, rng)
        placed: list[tuple[str, Rect]] = []
        if rng.random() < ZONES_P:
            _zones(width, height, bedrooms, rng, placed)
        else:
            _treemap((0, 0, width, height), items, rng, [want_corridor], placed)
        if all(_room_ok(lab if lab in PUBLIC_KINDS else "any", r) for lab, r in placed):
            return [lab for lab, _ in placed], [r for _, r in placed]
    raise _Reject


def _notch(
    labels: list[str], rects: list[Rect], width: int, height: int, rng: np.random.Generator
) -> None:
    """Pull the outer wall of one or two edge rooms inwards (L-shapes, recesses)."""
    for _ in range(int(rng.integers(1, 3))):
        cands = [i for i, lab in enumerate(labels) if lab != "living"]
        i = int(rng.choice(cands))
        x0, y0, x1, y1 = rects[i]
        on_edge = (("l", x0 == 0), ("r", x1 == width), ("t", y0 == 0), ("b", y1 == height))
        sides = [s for s, on in on_edge if on]
        if not sides:
            continue
        side = sides[int(rng.integers(len(sides)))]
        span = (x1 - x0) if side in "lr" else (y1 - y0)
        d = _snap(span * rng.uniform(0.2, 0.45))
        rects[i] = {
            "l": (x0 + d, y0, x1, y1),
            "r": (x0, y0, x1 - d, y1),
            "t": (x0, y0 + d, x1, y1),
            "b": (x0, y0, x1, y1 - d),
        }[side]


def _assign_kinds(
    labels: list[str], rects: list[Rect], rng: np.random.Generator
) -> tuple[list[str], list[tuple[int, int]]]:
    """Labels that make every room furnishable and reachable, and the door tree.

    The treemap fixed the sizes; the private and service labels are permuted
    over the rectangles until the rooms connect the way real apartments do
    (see `_door_tree`).
    """
    usable = _usable_walls(_segments(rects))
    movable = [i for i, lab in enumerate(labels) if lab not in PUBLIC_KINDS]
    for _ in range(LABEL_TRIES):
        if all(_room_ok(labels[i], rects[i]) for i in range(len(rects))):
            edges = _door_tree([_kind(lab) for lab in labels], usable, rng)
            if edges is not None:
                return labels, edges
        perm = rng.permutation(movable)
        labels = [
            labels[int(perm[movable.index(i)])] if i in movable else lab
            for i, lab in enumerate(labels)
        ]
    raise _Reject


def _add_balcony(
    labels: list[str], rects: list[Rect], edges: list[tuple[int, int]], rng: np.random.Generator
) -> None:
    """Maybe a balcony protruding from an exterior wall of the living room or a
    bedroom, with a door onto it (appended to ``labels``, ``rects`` and ``edges``)."""
    hosts = [
        s
        for s in _segments(rects)
        if s.other is None
        and s.b - s.a >= 260
        and (
            labels[s.room] == "living"
            or (_kind(labels[s.room]) == "bedroom" and rng.random() < 0.4)
        )
    ]
    if not hosts:
        return
    s = hosts[int(rng.integers(len(hosts)))]
    w = min(s.b - s.a, _snap(rng.uniform(2.4, 4.5) * 100))
    start = s.a + _snap(rng.uniform(0, s.b - s.a - w))
    depth = _snap(rng.uniform(*BALCONY_DEPTH_M) * 100)
    p, q = (s.pos, s.pos + s.normal * depth)
    lo, hi = min(p, q), max(p, q)
    r = (lo, start, hi, start + w) if s.vertical else (start, lo, start + w, hi)
    if not _overlaps(r, rects):
        labels.append("balcony")
        rects.append(r)
        edges.append((s.room, len(rects) - 1))


def _wall_thickness(
    segs: list[_Seg], kinds: list[str], rng: np.random.Generator
) -> dict[tuple[int, int], float]:
    """Thickness (m) of each shared wall, by room pair: a balcony's is an outer wall."""
    thickness: dict[tuple[int, int], float] = {}
    for s in segs:
        if s.other is not None:
            key = (min(s.room, s.other), max(s.room, s.other))
            if key not in thickness:
                outer = "balcony" in (kinds[s.room], kinds[s.other])
                thickness[key] = EXTERIOR_WALL_M if outer else float(rng.choice(INTERIOR_WALLS_M))
    return thickness


def _doors(
    edges: list[tuple[int, int]],
    usable: dict[tuple[int, int], list[_Seg]],
    kinds: list[str],
    rng: np.random.Generator,
) -> list[tuple[int, int, _Seg, int, int, bool]]:
    """A door on each tree edge, sometimes one more onto a public room (a loop)."""
    edges = [(min(a, b), max(a, b)) for a, b in edges]
    extra = [
        k for k in sorted(usable) if k not in edges and _door_cost(kinds[k[0]], kinds[k[1]]) <= 1.0
    ]
    if extra and rng.random() < 0.35:
        edges.append(extra[int(rng.integers(len(extra)))])
    doors = []
    for a, b in edges:
        options = usable[(a, b)]
        s = options[int(rng.integers(len(options)))]
        w = _snap(rng.uniform(*DOOR_WIDTH_M) * 100, 1)
        w = max(int(DOOR_WIDTH_M[0] * 100), min(w, s.b - s.a - 2 * int(OPENING_MARGIN_M * 100)))
        span = _place_opening(s, w, rng)
        if span is None:
            raise _Reject
        sliding = "balcony" in (kinds[a], kinds[b]) and rng.random() < 0.5
        doors.append((a, b, s, span[0], span[1], sliding))
    return doors


def _entrance(
    segs: list[_Seg],
    kinds: list[str],
    doors: list[tuple[int, int, _Seg, int, int, bool]],
    rng: np.random.Generator,
) -> tuple[_Seg, tuple[int, int]]:
    """The entrance door: in an exterior wall of the living room or corridor (or
    kitchen), clear of the interior doors."""
    ext = [s for s in segs if s.other is None and kinds[s.room] != "balcony"]
    ent_w = _snap(rng.uniform(*ENTRANCE_WIDTH_M) * 100, 1)
    cands = [s for s in ext if kinds[s.room] in PUBLIC_KINDS and s.b - s.a >= ent_w + 60]
    if not cands:
        cands = [s for s in ext if kinds[s.room] == "kitchen" and s.b - s.a >= ent_w + 60]
    if not cands:
        raise _Reject
    ent_seg = cands[int(rng.integers(len(cands)))]
    ent_span = _place_opening(ent_seg, ent_w, rng)
    if ent_span is None or any(
        _swing_blocks(ent_seg, *ent_span, s, d0, d1) for _, _, s, d0, d1, _ in doors
    ):
        raise _Reject
    return ent_seg, ent_span


def _windows(
    segs: list[_Seg],
    kinds: list[str],
    rects: list[Rect],
    ent_seg: _Seg,
    ent_span: tuple[int, int],
    rng: np.random.Generator,
) -> list[tuple[_Seg, int, int, Rect | None]]:
    """Windows (some bedroom ones as bay windows) in the exterior walls, longest first."""
    ent_w = ent_span[1] - ent_span[0]
    windows: list[tuple[_Seg, int, int, Rect | None]] = []
    bays: list[Rect] = []
    for s in sorted((s for s in segs if s.other is None), key=lambda s: -(s.b - s.a)):
        kind = kinds[s.room]
        if rng.random() > WINDOW_P[kind]:
            continue
        taken = [ent_span] if s is ent_seg else []
        room_has = [w for w in windows if w[0].room == s.room]
        if len(room_has) >= (2 if kind in ("living", "balcony") else 1):
            continue
        room_len = s.b - s.a - 2 * int(OPENING_MARGIN_M * 100) - (ent_w + 20 if taken else 0)
        w = min(room_len, _snap(rng.uniform(*WINDOW_WIDTH_M[kind]) * 100))
        if w < MIN_WINDOW_M * 100:
            continue
        span = _place_opening(s, w, rng, taken)
        if span is None:
            continue
        bay = None
        if kind == "bedroom" and rng.random() < 0.35 and w >= 140:
            bay = _bay_window(s, span, rng, rects, bays)
        windows.append((s, span[0], span[1], bay))
    return windows


def _bay_window(
    s: _Seg, span: tuple[int, int], rng: np.random.Generator, rects: list[Rect], bays: list[Rect]
) -> Rect | None:
    """The box of a bay window beyond ``span`` of ``s``, or None where it would touch
    a room or another bay (kept bays are appended to ``bays``)."""
    depth = _snap(rng.uniform(0.5, 0.7) * 100)
    p, q = s.pos, s.pos + s.normal * (depth + 12)
    lo, hi = min(p, q), max(p, q)
    r = (lo, span[0] - 15, hi, span[1] + 15) if s.vertical else (span[0] - 15, lo, span[1] + 15, hi)
    if _overlaps(r, rects) or _overlaps(r, bays, gap=30):
        return None
    bays.append(r)
    return r


# ----------------------------------------------------------------------------
# Rendering
# ----------------------------------------------------------------------------
class _Px:
    """Metre-centimetre to pixel mapping; identical cm give identical px."""

    def __init__(self, scale: float, ox: float, oy: float) -> None:
        self.s, self.ox, self.oy = scale, ox, oy

    def x(self, cm: float) -> int:
        return round(self.ox + cm * self.s / 100)

    def y(self, cm: float) -> int:
        return round(self.oy + cm * self.s / 100)

    def t(self, metres: float) -> int:
        return max(2, round(metres * self.s))


def _band(
    px: _Px, seg: _Seg, thick_m: float, a: float, b: float, extend: bool
) -> tuple[int, int, int, int]:
    """(c0, r0, c1, r1) of a wall band of ``thick_m`` centred on ``seg``'s line
    over [a, b) cm; ``extend`` adds half a thickness at both ends (corners)."""
    t = px.t(thick_m)
    if seg.vertical:
        c = px.x(seg.pos) - t // 2
        r0, r1 = px.y(a), px.y(b)
        if extend:
            r0, r1 = r0 - t // 2, r1 + t - t // 2
        return c, r0, c + t, r1
    r = px.y(seg.pos) - t // 2
    c0, c1 = px.x(a), px.x(b)
    if extend:
        c0, c1 = c0 - t // 2, c1 + t - t // 2
    return c0, r, c1, r + t


def _seg_thickness(lay: _Layout, seg: _Seg) -> float:
    if seg.other is None:
        if _kind(lay.labels[seg.room]) == "balcony":
            return min(BALCONY_WALL_M, lay.exterior_m)
        return lay.exterior_m
    return lay.thickness[(min(seg.room, seg.other), max(seg.room, seg.other))]


def _font(size: int, path: str | None = None) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    return ImageFont.load_default(size=size) if path is None else ImageFont.truetype(path, size)


def _fill_room(
    draw: ImageDraw.ImageDraw,
    box: tuple[int, int, int, int],
    kind: str,
    scale: float,
    rng: np.random.Generator,
) -> None:
    """Floor colour and pattern: tile grid or wood planks (with tone variation)."""
    base, line, pattern, pitch_m = FILLS[kind]
    c0, r0, c1, r1 = box
    draw.rectangle((c0, r0, c1 - 1, r1 - 1), fill=base)
    pitch = max(4, round(pitch_m * scale))
    if pattern == "tile":
        for x in range(c0 + pitch // 2, c1, pitch):
            draw.line((x, r0, x, r1 - 1), fill=line)
        for y in range(r0 + pitch // 2, r1, pitch):
            draw.line((c0, y, c1 - 1, y), fill=line)
        return
    horizontal = rng.random() < 0.8
    length = max(pitch * 4, round(1.2 * scale))
    lo, hi = (r0, r1) if horizontal else (c0, c1)
    for k, p in enumerate(range(lo, hi, pitch)):
        tone = int(rng.integers(-6, 7))
        shade = tuple(int(np.clip(v + tone, 0, 255)) for v in base)
        q = min(hi, p + pitch)
        if horizontal:
            draw.rectangle((c0, p, c1 - 1, q - 1), fill=shade)
            draw.line((c0, p, c1 - 1, p), fill=line)
            off = (k * 37) % length
            for x in range(c0 + off, c1, length):
                draw.line((x, p, x, q - 1), fill=line)
        else:
            draw.rectangle((p, r0, q - 1, r1 - 1), fill=shade)
            draw.line((p, r0, p, r1 - 1), fill=line)
            off = (k * 37) % length
            for y in range(r0 + off, r1, length):
                draw.line((p, y, q - 1, y), fill=line)


def _text_centre(
    draw: ImageDraw.ImageDraw,
    xy: tuple[float, float],
    text: str,
    font: ImageFont.FreeTypeFont,
    fill: tuple[int, int, int],
    background: tuple[int, int, int] | None = None,
) -> None:
    left, t, r, b = draw.textbbox((0, 0), text, font=font)
    x, y = xy[0] - (r - left) / 2 - left, xy[1] - (b - t) / 2 - t
    if background is not None:
        draw.rectangle((x + left - 2, y + t - 1, x + r + 1, y + b), fill=background)
    draw.text((x, y), text, font=font, fill=fill)


def _area_text(
    draw: ImageDraw.ImageDraw, xy: tuple[float, float], area_m2: float, style: DrawingStyle
) -> None:
    """ "12.50 m²" with a drawn superscript (the default font has no ²)."""
    font = _font(style.area_font_px, style.font)
    sup = _font(round(style.area_font_px * SUP_FONT_PX / AREA_FONT_PX), style.font)
    text = f"{area_m2:.2f} m"
    left, t, r, b = draw.textbbox((0, 0), text, font=font)
    sw = draw.textlength("2", font=sup)
    x = xy[0] - (r - left + sw) / 2 - left
    y = xy[1] - (b - t) / 2 - t
    draw.text((x, y), text, font=font, fill=TEXT)
    draw.text((x + r + 0.5, y + t - 3), "2", font=sup, fill=TEXT)


def _draw_door(
    draw: ImageDraw.ImageDraw,
    px: _Px,
    seg: _Seg,
    start: int,
    end: int,
    thick_m: float,
    into: int,
    hinge_low: bool,
) -> None:
    """Door leaf and swing arc on the face of the wall towards side ``into``
    (+1/-1 along the wall normal axis)."""
    t = px.t(thick_m)
    w_px = (px.y(end) - px.y(start)) if seg.vertical else (px.x(end) - px.x(start))
    if seg.vertical:
        face = px.x(seg.pos) - t // 2 + (t if into > 0 else 0)
        hinge = (face, px.y(start) if hinge_low else px.y(end))
        tip = (face + into * w_px, hinge[1])
        start_deg = 0 if into > 0 else 180
        sweep = 90 if (into > 0) == hinge_low else -90
    else:
        face = px.y(seg.pos) - t // 2 + (t if into > 0 else 0)
        hinge = (px.x(start) if hinge_low else px.x(end), face)
        tip = (hinge[0], face + into * w_px)
        start_deg = 90 if into > 0 else 270
        sweep = -90 if (into > 0) == hinge_low else 90
    box = (hinge[0] - w_px, hinge[1] - w_px, hinge[0] + w_px, hinge[1] + w_px)
    a0, a1 = sorted((start_deg, start_deg + sweep))
    draw.pieslice(box, a0, a1, fill=DOOR_SWING_FILL)
    draw.arc(box, a0, a1, fill=DOOR_LINE, width=1)
    draw.line((hinge, tip), fill=DOOR_LINE, width=2)


def _render(lay: _Layout, rng: np.random.Generator, size_px: int) -> GeneratedPlan:
    """Draw the layout; raises `_Reject` when it cannot fit the canvas at a usual scale."""
    bay_rects = [(s, bay) for s, _, _, bay in lay.windows if bay is not None]
    extent = _extent(lay.rects + [r for _, r in bay_rects])
    px = _fit(extent, rng, size_px)
    img = Image.new("RGB", (size_px, size_px), WHITE)
    draw = ImageDraw.Draw(img)
    kinds = [_kind(lab) for lab in lay.labels]
    boxes = [(px.x(r[0]), px.y(r[1]), px.x(r[2]), px.y(r[3])) for r in lay.rects]
    for box, kind in zip(boxes, kinds):
        _fill_room(draw, box, kind, px.s, rng)
    wall, free, doors, entrance = _walls_and_openings(lay, px, boxes, (size_px, size_px))
    grey = int(rng.integers(WALL_GREY_RANGE[0], WALL_GREY_RANGE[1] + 1))
    arr = np.asarray(img).copy()
    arr[wall] = (grey, grey + 1, grey + 3)
    img = Image.fromarray(arr)
    draw = ImageDraw.Draw(img)
    _draw_windows(draw, lay, px, rng)
    _draw_bays(draw, px, bay_rects, lay.exterior_m)
    _draw_doors(draw, lay, px, kinds, doors, entrance, rng)
    rooms = _label_rooms(draw, lay, px, boxes, kinds)
    if lay.style.dimensions:
        _dimensions(draw, lay, px, extent, bay_rects)
    return GeneratedPlan(img, free, px.s, tuple(rooms), tuple(doors), entrance)


def _extent(rects: list[Rect]) -> Rect:
    """The bounding box (cm) of everything drawn."""
    return (
        min(r[0] for r in rects),
        min(r[1] for r in rects),
        max(r[2] for r in rects),
        max(r[3] for r in rects),
    )


def _fit(extent: Rect, rng: np.random.Generator, size_px: int) -> _Px:
    """A scale in the usual range at which the drawing fills most of the canvas, centred."""
    ex0, ey0, ex1, ey1 = extent
    extent_m = max(ex1 - ex0, ey1 - ey0) / 100 + EXTERIOR_WALL_M
    hi_scale = min(PX_PER_M_RANGE[1], MAX_EXTENT_PX * size_px / 800 / extent_m)
    if hi_scale < PX_PER_M_RANGE[0] * size_px / 800:
        raise _Reject
    target = rng.uniform(*FILL_FRACTION) * size_px / extent_m
    scale = float(np.clip(target, PX_PER_M_RANGE[0] * size_px / 800, hi_scale))
    ox = size_px / 2 - (ex0 + ex1) / 2 * scale / 100
    oy = size_px / 2 - (ey0 + ey1) / 2 * scale / 100
    return _Px(scale, round(ox), round(oy))


def _walls_and_openings(
    lay: _Layout, px: _Px, boxes: list[tuple[int, int, int, int]], shape: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray, list[Door], Door]:
    """The wall mask with the openings cut out, the exact free mask, the doors and the
    entrance. The entrance is neither wall nor floor: it leads outside."""
    wall = np.zeros(shape, bool)
    for s in lay.segs:
        c0, r0, c1, r1 = _band(px, s, _seg_thickness(lay, s), s.a, s.b, extend=True)
        wall[r0:r1, c0:c1] = True
    inside = np.zeros(shape, bool)
    for c0, r0, c1, r1 in boxes:
        inside[r0:r1, c0:c1] = True
    door_cuts = np.zeros(shape, bool)
    doors = []
    for a, b, s, d0, d1, sliding in lay.doors:
        c0, r0, c1, r1 = _band(px, s, lay.thickness[(a, b)], d0, d1, extend=False)
        door_cuts[r0:r1, c0:c1] = True
        doors.append(Door((a, b), (c0, r0, c1, r1), _width_px(s, (c0, r0, c1, r1)), sliding))
    ent_seg, e0, e1 = lay.entrance
    ent_rect = _band(px, ent_seg, lay.exterior_m, e0, e1, extend=False)
    entrance = Door((ent_seg.room,), ent_rect, _width_px(ent_seg, ent_rect))
    wall &= ~door_cuts
    ec0, er0, ec1, er1 = ent_rect
    wall[er0:er1, ec0:ec1] = False
    free = (inside & ~wall) | door_cuts
    free[er0:er1, ec0:ec1] = False
    return wall, free, doors, entrance


def _width_px(seg: _Seg, rect: tuple[int, int, int, int]) -> int:
    """Clear width of an opening cut through ``seg``: its extent along the wall."""
    c0, r0, c1, r1 = rect
    return (r1 - r0) if seg.vertical else (c1 - c0)


def _draw_windows(
    draw: ImageDraw.ImageDraw, lay: _Layout, px: _Px, rng: np.random.Generator
) -> None:
    """Windows: white strips in the wall with one or two thin parallel lines."""
    for s, a, b, _bay in lay.windows:
        c0, r0, c1, r1 = _band(px, s, _seg_thickness(lay, s), a, b, extend=False)
        draw.rectangle((c0, r0, c1 - 1, r1 - 1), fill=WHITE, outline=WINDOW_LINE)
        n_lines = 1 + int(rng.integers(0, 2))
        for k in range(1, n_lines + 1):
            if s.vertical:
                x = c0 + round((c1 - c0) * k / (n_lines + 1))
                draw.line((x, r0, x, r1 - 1), fill=WINDOW_LINE)
            else:
                y = r0 + round((r1 - r0) * k / (n_lines + 1))
                draw.line((c0, y, c1 - 1, y), fill=WINDOW_LINE)


def _draw_bays(
    draw: ImageDraw.ImageDraw, px: _Px, bay_rects: list[tuple[_Seg, Rect]], wall_m: float
) -> None:
    """Bay windows: a light box with a seat beyond the outer wall face."""
    for s, r in bay_rects:
        bx0, by0, bx1, by1 = px.x(r[0]), px.y(r[1]), px.x(r[2]), px.y(r[3])
        t = px.t(wall_m)
        # keep the box off the wall itself: it starts at the outer wall face
        if s.vertical:
            if s.normal > 0:
                bx0 += t // 2
            else:
                bx1 -= t - t // 2
        elif s.normal > 0:
            by0 += t // 2
        else:
            by1 -= t - t // 2
        draw.rectangle((bx0, by0, bx1 - 1, by1 - 1), fill=WHITE, outline=BAY_OUTLINE, width=2)
        inset = max(3, int(0.08 * px.s))
        draw.rectangle(
            (bx0 + inset, by0 + inset, bx1 - 1 - inset, by1 - 1 - inset),
            fill=BAY_SEAT,
            outline=BAY_OUTLINE,
        )


def _draw_doors(
    draw: ImageDraw.ImageDraw,
    lay: _Layout,
    px: _Px,
    kinds: list[str],
    doors: list[Door],
    entrance: Door,
    rng: np.random.Generator,
) -> None:
    """Door openings: a light threshold, then a leaf and swing, or sliding panels."""
    # A door swings into the more private room of the two.
    rank = {"balcony": 0, "living": 1, "corridor": 1, "kitchen": 2, "bedroom": 2, "bath": 3}
    for (a, b, s, d0, d1, sliding), door in zip(lay.doors, doors):
        c0, r0, c1, r1 = door.rect
        draw.rectangle((c0, r0, c1 - 1, r1 - 1), fill=WHITE, outline=THRESHOLD_LINE)
        if sliding:
            _draw_sliding_panels(draw, s, door.rect)
            continue
        if {kinds[a], kinds[b]} == {"living", "corridor"} and rng.random() < 0.6:
            continue  # an open passage without a leaf
        target = (
            a
            if rank[kinds[a]] > rank[kinds[b]]
            or (rank[kinds[a]] == rank[kinds[b]] and rng.random() < 0.5)
            else b
        )
        into = s.normal if target == s.other else -s.normal
        _draw_door(draw, px, s, d0, d1, lay.thickness[(a, b)], into, bool(rng.random() < 0.5))
    ec0, er0, ec1, er1 = entrance.rect
    draw.rectangle((ec0, er0, ec1 - 1, er1 - 1), fill=WHITE, outline=THRESHOLD_LINE)
    ent_seg, e0, e1 = lay.entrance
    _draw_door(draw, px, ent_seg, e0, e1, lay.exterior_m, -ent_seg.normal, bool(rng.random() < 0.5))


def _draw_sliding_panels(
    draw: ImageDraw.ImageDraw, s: _Seg, rect: tuple[int, int, int, int]
) -> None:
    """Two overlapping panel lines across a sliding door's opening."""
    c0, r0, c1, r1 = rect
    for k in (1, 2):
        if s.vertical:
            x = c0 + round((c1 - c0) * k / 3)
            draw.line((x, r0, x, r0 + (r1 - r0) * 2 // 3), fill=WINDOW_LINE, width=1)
        else:
            y = r0 + round((r1 - r0) * k / 3)
            draw.line(
                (c0 + (c1 - c0) // 3 * (k - 1), y, c0 + (c1 - c0) // 3 * (k + 1), y),
                fill=WINDOW_LINE,
                width=1,
            )


def _label_rooms(
    draw: ImageDraw.ImageDraw,
    lay: _Layout,
    px: _Px,
    boxes: list[tuple[int, int, int, int]],
    kinds: list[str],
) -> list[Room]:
    """Each room's name (the longest that fits) and area; returns the rooms."""
    names, seen_bed = [], 0
    for lab in lay.labels:
        if lab == "bedroom":
            seen_bed += 1
            names.append((f"Bedroom {seen_bed + 1}", f"Bed {seen_bed + 1}", ""))
        else:
            names.append(NAMES[lab])
    rooms = []
    label_font = _font(lay.style.label_font_px, lay.style.font)
    for i, (r, box) in enumerate(zip(lay.rects, boxes)):
        room_w = box[2] - box[0] - px.t(lay.exterior_m) - 6
        name = next(
            (n for n in names[i] if n and draw.textlength(n, font=label_font) <= room_w), ""
        )
        rooms.append(Room(names[i][0], kinds[i], box))
        cy, cx = (box[1] + box[3]) / 2, (box[0] + box[2]) / 2
        wall_m = lay.exterior_m
        area = max(0.0, (r[2] - r[0]) / 100 - wall_m) * max(0.0, (r[3] - r[1]) / 100 - wall_m)
        if name:
            _text_centre(draw, (cx, cy - 8), name, label_font, TEXT)
        if lay.style.areas:
            _area_text(draw, (cx, cy + 8), area, lay.style)
    return rooms


def _dimensions(
    draw: ImageDraw.ImageDraw, lay: _Layout, px: _Px, extent: Rect, bay_rects: list
) -> None:
    """Segment and overall dimension lines (mm) on all four sides."""
    font = _font(lay.style.dim_font_px, lay.style.font)
    above = lay.style.dim_font_px // 2 + 3  # text centre above its line, clear of it
    ex0, ey0, ex1, ey1 = extent
    half_wall = px.t(lay.exterior_m) // 2 + 2
    for side in ("t", "b", "l", "r"):
        vertical_line = side in "lr"
        normal = -1 if side in "tl" else 1
        breaks = set()
        for s in lay.segs:
            if s.other is None and s.vertical == vertical_line and s.normal == normal:
                breaks |= {s.a, s.b}
        if not breaks:
            continue
        pts = sorted(breaks)
        if side == "t":
            base = px.y(ey0) - half_wall
        elif side == "b":
            base = px.y(ey1) + half_wall
        elif side == "l":
            base = px.x(ex0) - half_wall
        else:
            base = px.x(ex1) + half_wall
        for level, off in enumerate(DIM_OFFSETS_PX):
            line = base + normal * off
            seq = pts if level == 0 else [pts[0], pts[-1]]
            to_px = px.x if not vertical_line else px.y
            p0, p1 = to_px(seq[0]), to_px(seq[-1])
            if vertical_line:
                draw.line((line, p0, line, p1), fill=DIM_LINE)
            else:
                draw.line((p0, line, p1, line), fill=DIM_LINE)
            for v in seq:
                q = to_px(v)
                if vertical_line:
                    draw.line((line - TICK_PX, q, line + TICK_PX, q), fill=DIM_LINE)
                else:
                    draw.line((q, line - TICK_PX, q, line + TICK_PX), fill=DIM_LINE)
            for u, v in pairwise(seq):
                text = str((v - u) * 10)
                mid = (to_px(u) + to_px(v)) / 2
                room = abs(to_px(v) - to_px(u))
                tw = draw.textlength(text, font=font)
                if vertical_line:
                    if room < 16:
                        continue
                    _text_centre(draw, (line, mid), text, font, DIM_TEXT, background=WHITE)
                else:
                    if room < tw + 4:
                        continue
                    _text_centre(draw, (mid, line - above), text, font, DIM_TEXT)


def generate_plan(
    bedrooms: int, seed: int, *, size_px: int = 800, style: DrawingStyle | None = None
) -> GeneratedPlan:
    """A random apartment plan with ``bedrooms`` bedrooms (1-4), deterministic in
    ``(bedrooms, seed, size_px)``, drawn in ``style`` (default: `DrawingStyle()`)."""
    if bedrooms not in AREA_RANGE_M2:
        raise ValueError(f"bedrooms must be 1-4, got {bedrooms}")
    if size_px < 400:
        raise ValueError(f"size_px must be at least 400, got {size_px}")
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFFFFFFFFFF, bedrooms, size_px])
    for _ in range(MAX_LAYOUT_TRIES):
        try:
            return _render(_layout(bedrooms, rng).styled(style or DrawingStyle()), rng, size_px)
        except _Reject:
            continue
    raise RuntimeError(f"no valid layout for bedrooms={bedrooms} seed={seed}")  # pragma: no cover


def plan_seed(seed: int, bedrooms: int, index: int) -> int:
    """The seed of plan ``index`` of the ``bedrooms`` set, derived from ``seed``."""
    return int(np.random.SeedSequence([int(seed), bedrooms, index]).generate_state(1)[0])


def generate_plan_set(
    out_dir: Path, *, per_set: int = 20, seed: int = 0, varied: bool = False
) -> list[Path]:
    """Write ``{k}bed-{nn:02d}.png`` for k = 1..4, nn = 1..per_set; return the paths.

    ``varied`` draws each plan in its own `varied_style` (walls, fonts, labels), so the
    set exercises the scale reader; the shipped ``plans/`` are the plain set.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for bedrooms in range(1, 5):
        for n in range(1, per_set + 1):
            one_seed = plan_seed(seed, bedrooms, n)
            style = varied_style(one_seed) if varied else None
            plan = generate_plan(bedrooms, one_seed, style=style)
            path = out_dir / f"{bedrooms}bed-{n:02d}.png"
            plan.image.save(path, format="PNG", optimize=False)
            paths.append(path)
    return paths
