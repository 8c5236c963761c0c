"""Generated plans through the image converter: it must recover the generator's truth."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from vin_doom.plans.generator import generate_plan
from vin_doom.plans.image import image_to_mask


@pytest.mark.parametrize("bedrooms", [1, 2, 3, 4])
@pytest.mark.parametrize("seed", [0, 1])
def test_converter_recovers_generated_plan(bedrooms, seed):
    plan = generate_plan(bedrooms, seed)
    mask = image_to_mask(np.asarray(plan.image))
    truth, found = plan.free, mask.free
    iou = (truth & found).sum() / (truth | found).sum()
    assert iou > 0.9
    # Nothing outside the apartment: at most a thin rim of misplaced pixels.
    assert (found & ~truth).sum() < 0.01 * truth.sum()
    # The scale comes from the printed dimensions, within 3% of the generator's.
    assert mask.scale_source == "dimensions"
    assert mask.px_per_m == pytest.approx(plan.px_per_m, rel=0.03)
    # Every room is found and all rooms are one connected apartment.
    labels, _ = ndimage.label(found)
    centre_labels = set()
    for room in plan.rooms:
        row, col = room.centre
        window = labels[row - 3 : row + 4, col - 3 : col + 4]
        assert window.any(), f"{room.name} not found"
        centre_labels.add(int(window.max()))
    assert len(centre_labels) == 1
