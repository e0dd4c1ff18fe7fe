"""What the camera posts on the blackboard: a greyscale frame at its stamp (topic ``camera``).

A frame is not a :class:`framework.observations.RawReading`: the core records raw readings
as one scalar series per channel, which is no way to keep 307,200 pixels. The frames reach
the recording as snapshots instead (:mod:`plugins.vision.snapshots`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from framework.observations import Observation

TOPIC_CAMERA = "camera"


@dataclass(frozen=True, slots=True)
class CameraFrame(Observation):
    """An 8-bit greyscale image ``(rows, cols)`` as the camera delivered it (distorted),
    exposed at ``stamp_ns``, with the projector on."""

    image: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.uint8))
