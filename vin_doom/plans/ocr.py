"""Text on a plan image, read offline by RapidOCR (PP-OCR models shipped in its wheel).

`read_texts` returns every recognised text with its box; `vin_doom.plans.dimensions`
decides which are dimension numbers and room areas. The engine is made once per
process, on one thread: `vin build-wads` already runs one process per core.
"""

from __future__ import annotations

import functools
import logging
from typing import Any

import numpy as np

from vin_doom.plans.dimensions import Text

#: Recognitions below this confidence are dropped.
MIN_SCORE = 0.5


class OcrUnavailable(RuntimeError):
    """No OCR engine could be loaded (rapidocr-onnxruntime missing or broken)."""


@functools.lru_cache(maxsize=1)
def _engine() -> Any:
    try:
        from rapidocr_onnxruntime import RapidOCR
    except ImportError as error:  # the scale then falls back to the walls, and says so
        raise OcrUnavailable(f"rapidocr-onnxruntime is not installed ({error})") from None
    # RapidOCR logs each call at INFO/WARNING; its findings are reported by vin itself.
    logging.getLogger("RapidOCR").setLevel(logging.ERROR)
    return RapidOCR(intra_op_num_threads=1, inter_op_num_threads=1, use_cls=False)


def read_texts(rgb: np.ndarray) -> list[Text]:
    """Every text RapidOCR finds in an (H, W, 3) RGB image, boxes as (col0, row0, col1, row1).

    Raises `OcrUnavailable` when the engine cannot be loaded.
    """
    engine = _engine()
    bgr = np.ascontiguousarray(rgb[..., ::-1])  # RapidOCR takes OpenCV's channel order
    result, _ = engine(bgr)
    texts = []
    for points, text, score in result or ():
        if float(score) < MIN_SCORE:
            continue
        xs = [float(p[0]) for p in points]
        ys = [float(p[1]) for p in points]
        texts.append(Text(str(text), (min(xs), min(ys), max(xs), max(ys)), float(score)))
    return texts
