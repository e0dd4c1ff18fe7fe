"""Where the eight IR sensors sit on the vehicle and where they look (Appendix B, SCREEN.C).

Vehicle frame: x forward, y left, metres; origin at the centre of the front edge of the
outline SCREEN.C draws (510 mm long, 720 mm wide). SCREEN.C gives positions in mm on the
screen, x across from the vehicle's left edge and y up from its rear edge, and directions in
degrees with 90 = straight ahead.

The file is inconsistent: its ``cosAngle``/``sinAngle`` tables do not match its
``direction`` array (0.61566/0.7880 is 52 degrees, not 55; -0.1908/0.9816 is 101, not 75;
0.17364/0.9848 is 80, not 105). gridfuse takes the explicit ``direction`` array as the
documented default; the angles from the cos/sin tables are kept as
:data:`COS_SIN_TABLE_DIRECTIONS_DEG` and either can be set per sensor in YAML.
"""

from __future__ import annotations

import math

import numpy as np

VEHICLE_OUTLINE_MM = (510.0, 720.0)  # VEH_LENHT_MM, VEH_WIDTH_MM
SCREEN_POSITIONS_MM = (
    (700, 40), (700, 490), (650, 490), (600, 490), (130, 490), (80, 490), (30, 490), (30, 40),
)  # fmt: skip
DIRECTIONS_DEG = (55.0, 75.0, 110.0, 60.0, 120.0, 70.0, 105.0, 125.0)
_COS = (0.61566, -0.1908, -0.45399, 0.5299, -0.5446, 0.43837, 0.17364, -0.6427)
_SIN = (0.7880, 0.9816, 0.8910, 0.8480, 0.83867, 0.89879, 0.9848, 0.766)
COS_SIN_TABLE_DIRECTIONS_DEG = tuple(
    round(math.degrees(math.atan2(s, c)), 2) for c, s in zip(_COS, _SIN, strict=True)
)
BEAM_WIDTH_DEG = 6.0  # effective beam width of one Pentax module (3.4.3)


def screen_to_vehicle(x_mm: float, y_mm: float) -> tuple[float, float]:
    """SCREEN.C millimetres to the vehicle frame in metres (x forward, y left)."""
    length, width = VEHICLE_OUTLINE_MM
    return ((y_mm - length) / 1000.0, (width / 2.0 - x_mm) / 1000.0)


def direction_to_heading(direction_deg: float) -> float:
    """SCREEN.C direction (degrees, 90 = ahead, larger = left) to a vehicle heading, radians."""
    return math.radians(direction_deg - 90.0)


def default_mounting() -> tuple[np.ndarray, np.ndarray]:
    """Beam origins ``(8, 2)`` m and headings ``(8,)`` rad of the thesis's array."""
    origins = np.array([screen_to_vehicle(x, y) for x, y in SCREEN_POSITIONS_MM])
    headings = np.array([direction_to_heading(d) for d in DIRECTIONS_DEG])
    return origins, headings


DEFAULT_MOUNTING = default_mounting()
