"""The thesis's IR calibration table (fig. 3.21, section 3.4.4) as constants.

Average raw readings of the eight Pentax sensors, in units of 500 ns (the controller's
16-bit pulse width), against a white matte target at 16 measured distances. The first row
is printed "18'" but lies before 2 ft: it is 18 inches, i.e. 1.5 ft. Distances are in feet
in the thesis and converted here with the exact definition 1 ft = 0.3048 m.

Sensor 1's first reading (158 at 1.5 ft) is far below the other sensors' (609..948) but
still below its own 2 ft reading, so the column stays monotone and is kept as printed.
"""

from __future__ import annotations

FOOT_M = 0.3048
"""One international foot in metres (exact by definition)."""

RAW_UNIT_S = 500e-9
"""Duration of one raw count: the pulse width is reported in units of 500 ns."""

LUT_STEP_RAW = 64
"""Spacing of the controller's calibration-table entries: 32 us / 500 ns = 64 raw counts."""

SENSOR_NAMES: tuple[str, ...] = ("s1", "s2", "s3", "s4", "s5", "s6", "s7", "s8")

DISTANCES_FT: tuple[float, ...] = (
    1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.0, 13.0, 14.0, 15.0, 16.0,
)  # fmt: skip

DISTANCES_M: tuple[float, ...] = tuple(ft * FOOT_M for ft in DISTANCES_FT)

# One row per distance (as printed in fig. 3.21), one column per sensor s1..s8.
RAW_500NS: tuple[tuple[int, ...], ...] = (
    (158, 712, 668, 932, 609, 948, 709, 878),  # 1.5 ft (printed 18')
    (2682, 2942, 2826, 3095, 2822, 3081, 2861, 2963),  # 2 ft
    (5396, 5794, 5705, 5965, 5708, 5956, 5660, 5620),  # 3 ft
    (6741, 7272, 7156, 7411, 7178, 7412, 7086, 7005),  # 4 ft
    (7529, 8113, 8002, 8250, 8027, 8246, 7866, 7793),  # 5 ft
    (8061, 8695, 8569, 8825, 8603, 8816, 8419, 8340),  # 6 ft
    (8432, 9098, 8967, 9215, 9009, 9210, 8842, 8717),  # 7 ft
    (8712, 9401, 9264, 9508, 9304, 9498, 9160, 9000),  # 8 ft
    (8923, 9625, 9494, 9738, 9534, 9727, 9399, 9219),  # 9 ft
    (9099, 9816, 9674, 9931, 9719, 9893, 9581, 9397),  # 10 ft
    (9253, 9979, 9839, 10088, 9871, 10031, 9739, 9548),  # 11 ft
    (9347, 10095, 9955, 10205, 9987, 10134, 9846, 9656),  # 12 ft
    (9450, 10213, 10056, 10300, 10101, 10223, 9945, 9742),  # 13 ft
    (9535, 10313, 10149, 10407, 10196, 10318, 10038, 9836),  # 14 ft
    (9591, 10366, 10178, 10447, 10249, 10363, 10094, 9886),  # 15 ft
    (9654, 10427, 10241, 10509, 10325, 10417, 10129, 9914),  # 16 ft
)


def sensor_column(index: int) -> tuple[int, ...]:
    """Raw readings of sensor ``index`` (0-based: 0 is s1) at ``DISTANCES_FT``, near to far."""
    return tuple(row[index] for row in RAW_500NS)
