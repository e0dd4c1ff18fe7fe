"""IR calibration (thesis 3.4.4, fig. 3.21): conversions, files, fitting, ``calibrate``.

Expected values come from the thesis's table, typed in below from fig. 3.21 (first row
printed 18', i.e. 18 inches = 1.5 ft), not from the code under test.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from framework.config.errors import ConfigError
from plugins.ir_pentax import calibration_data
from plugins.ir_pentax.calibrate_cli import (
    calibrate_main,
    fit_calibration,
    isotonic_increasing,
    read_samples,
)
from plugins.ir_pentax.calibration import (
    STATUS_BEYOND_RANGE,
    STATUS_OK,
    STATUS_TOO_NEAR,
    CalibrationTable,
    SensorCalibration,
    default_calibration,
    load_calibration,
    pchip_slopes,
    save_calibration,
)

FIG_3_21 = """
1.5  158  712  668  932  609  948  709  878
2   2682 2942 2826 3095 2822 3081 2861 2963
3   5396 5794 5705 5965 5708 5956 5660 5620
4   6741 7272 7156 7411 7178 7412 7086 7005
5   7529 8113 8002 8250 8027 8246 7866 7793
6   8061 8695 8569 8825 8603 8816 8419 8340
7   8432 9098 8967 9215 9009 9210 8842 8717
8   8712 9401 9264 9508 9304 9498 9160 9000
9   8923 9625 9494 9738 9534 9727 9399 9219
10  9099 9816 9674 9931 9719 9893 9581 9397
11  9253 9979 9839 10088 9871 10031 9739 9548
12  9347 10095 9955 10205 9987 10134 9846 9656
13  9450 10213 10056 10300 10101 10223 9945 9742
14  9535 10313 10149 10407 10196 10318 10038 9836
15  9591 10366 10178 10447 10249 10363 10094 9886
16  9654 10427 10241 10509 10325 10417 10129 9914
"""
_ROWS = np.array([[float(v) for v in line.split()] for line in FIG_3_21.strip().splitlines()])
FEET = _ROWS[:, 0]
METRES = FEET * 0.3048
RAW = _ROWS[:, 1:]  # (16 distances, 8 sensors)
DATA = Path(calibration_data.__file__).parent / "data"


@pytest.fixture(scope="module")
def table() -> CalibrationTable:
    return default_calibration()


def sweep(cal: SensorCalibration, step: float = 0.25) -> np.ndarray:
    return np.append(np.arange(cal.raw[0], cal.raw[-1], step), cal.raw[-1])


def test_constants_match_fig_3_21():
    assert calibration_data.DISTANCES_FT == tuple(FEET)
    assert np.array_equal(np.array(calibration_data.RAW_500NS), RAW)
    assert calibration_data.DISTANCES_M == tuple(METRES)
    assert calibration_data.DISTANCES_M[0] == pytest.approx(0.4572, abs=1e-15)
    assert calibration_data.LUT_STEP_RAW * calibration_data.RAW_UNIT_S == pytest.approx(32e-6)


def test_sensor_1_keeps_its_low_first_entry(table):
    assert table.sensor("s1").raw[0] == 158
    assert table.interpolate("s1", 158)[0] == pytest.approx(0.4572, abs=1e-12)


@pytest.mark.parametrize("s", range(8))
def test_table_raws_give_table_distances(table, s):
    rng, status = table.interpolate(s, RAW[:, s].astype(np.int64))
    assert np.all(status == STATUS_OK)
    np.testing.assert_allclose(rng, METRES, rtol=0, atol=1e-9)
    rng, status = table.lookup_table(s, RAW[:, s].astype(np.int64))
    assert np.all(status == STATUS_OK)
    np.testing.assert_allclose(rng, METRES, rtol=0, atol=1e-9)  # the points are entries


def test_pchip_slopes_by_hand():
    # x = 0, 1, 3; y = 0, 1, 2: secants 1 and 0.5, h = 1 and 2
    m = pchip_slopes(np.array([0.0, 1.0, 3.0]), np.array([0.0, 1.0, 2.0]))
    # interior: (w1 + w2) / (w1/d0 + w2/d1), w1 = 2*2 + 1 = 5, w2 = 2 + 2*1 = 4
    assert m[1] == pytest.approx(9 / (5 / 1 + 4 / 0.5))
    # ends: ((2 h0 + h1) d0 - h0 d1) / (h0 + h1), same for the far end mirrored
    assert m[0] == pytest.approx((4 * 1 - 0.5) / 3)
    assert m[2] == pytest.approx((5 * 0.5 - 2 * 1) / 3)
    # a flat stretch gets a zero slope at the turn (sign change of the secants)
    assert pchip_slopes(np.array([0.0, 1, 2]), np.array([0.0, 1, 1]))[1] == 0.0


@pytest.mark.parametrize("s", range(8))
def test_interpolation_is_monotone_without_overshoot(table, s):
    cal = table.sensor(s)
    raw = sweep(cal, 0.1)
    rng, _ = table.interpolate(s, raw)
    assert np.all(np.diff(rng) >= 0)
    piece = np.clip(np.searchsorted(cal.raw, raw, side="right") - 1, 0, len(cal.raw) - 2)
    assert np.all(rng >= METRES[piece] - 1e-12)
    assert np.all(rng <= METRES[piece + 1] + 1e-12)


def _lut_error(table: CalibrationTable, s: int) -> tuple[np.ndarray, np.ndarray]:
    raw = sweep(table.sensor(s))
    lut, _ = table.lookup_table(s, raw)
    cubic, _ = table.interpolate(s, raw)
    return cubic, np.abs(lut - cubic)


@pytest.mark.parametrize("s", range(8))
def test_lut_agrees_with_interpolation_within_1cm_inside_the_table(table, s):
    cubic, err = _lut_error(table, s)
    assert len(cubic) > 1000
    assert err.max() < 0.01
    # every span between two entries lies inside one cubic piece, so the Hermite through
    # the entries' ranges and slopes is that piece: agreement to rounding, not just 1 cm
    assert err.max() < 1e-9


def _chord_error(table: CalibrationTable, s: int) -> np.ndarray:
    """|chord between the LUT's entries - PCHIP| over the sweep (a range-only table)."""
    cal = table.sensor(s)
    raw = sweep(cal)
    chord = np.interp(raw, cal.lut_raw, cal.lut_m)
    return np.abs(chord - table.interpolate(s, raw)[0])


def test_a_range_only_table_would_miss_1cm_at_the_far_end(table):
    """Why each entry carries its slope: a chord over 64 counts cuts across the far end.

    From 14 ft on the curve bends within less than one LUT step (s3: 29 counts from 14 to
    15 ft, s8: 28 from 15 to 16), so a straight line between two entries misses the curve,
    even with the calibration points themselves as entries. An 8-count step would make 1 cm
    with chords, at eight times the entries.
    """
    worst = {s: _chord_error(table, s).max() for s in range(8)}
    print(
        "\nmax |chord LUT - PCHIP| per sensor, m:",
        {f"s{s + 1}": round(float(e), 4) for s, e in worst.items()},
    )
    assert 0.01 < max(worst.values()) < 0.05
    assert max(worst, key=worst.get) == 2  # s3, whose 14-15 ft step is 29 counts
    assert worst[0] < 0.01  # s1 never has two points closer than 56 counts
    fine = default_calibration(lut_step_raw=8)
    assert max(_chord_error(fine, s).max() for s in range(8)) < 0.01
    # with slopes the thesis's 64-count step is enough
    assert max(_lut_error(table, s)[1].max() for s in range(8)) < 0.01


def test_lut_blocks_are_raw_div_64_and_entries_hold_the_curves_slope(table):
    for cal in table:
        first = int(cal.raw[0]) // 64
        starts = np.maximum(64 * (first + np.arange(len(cal.lut_block))), cal.raw[0])
        # each 32 us block points at the last entry at or below its start
        assert np.all(cal.lut_raw[cal.lut_block] <= starts)
        nxt = np.minimum(cal.lut_block + 1, len(cal.lut_raw) - 1)
        assert np.all((cal.lut_raw[nxt] > starts) | (nxt == len(cal.lut_raw) - 1))
        # the stored slope (m per count) is the interpolant's derivative there
        inner = cal.lut_raw[1:-1]
        h = 1e-4
        numeric = (cal.interpolate(inner + h) - cal.interpolate(inner - h)) / (2 * h)
        np.testing.assert_allclose(cal.lut_slope[1:-1], numeric, rtol=1e-5, atol=1e-9)


def test_lut_index_is_raw_div_64_and_a_floor_lookup_would_be_far_off(table):
    cal = table.sensor("s8")
    grid = np.setdiff1d(cal.lut_raw, cal.raw)
    assert np.all(grid % 64 == 0) and np.all(np.diff(grid) == 64)  # every 32 us
    assert set(cal.raw) <= set(cal.lut_raw)  # the calibration points are entries too
    assert (cal.lut_raw[0], cal.lut_raw[-1]) == (878, 9914)  # ends pinned to the table
    # what "raw as index" alone (no interpolation between entries) would return:
    raw = sweep(cal)
    j = np.searchsorted(cal.lut_raw, raw, side="right") - 1  # the entry at or below raw
    floor_err = np.abs(cal.lut_m[j] - table.interpolate(7, raw)[0])
    assert 0.25 < floor_err.max() < 0.35  # with the calibration points as entries


@pytest.mark.parametrize("method", ["lookup_table", "interpolate"])
def test_outside_the_table_is_nan_and_flagged_never_extrapolated(table, method):
    raw = np.array([0, 157, 158, 9654, 9655, 65535])
    rng, status = table.convert("s1", raw, method)
    assert status.dtype == np.uint8 and rng.dtype == np.float64
    assert status.tolist() == [2, 2, 0, 0, 1, 1]
    assert np.isnan(rng[[0, 1, 4, 5]]).all()
    assert rng[2] == pytest.approx(METRES[0], abs=1e-9) and rng[3] == pytest.approx(METRES[-1])
    assert (STATUS_OK, STATUS_BEYOND_RANGE, STATUS_TOO_NEAR) == (0, 0b01, 0b10)
    assert table.convert(0, np.nan, method)[1] == STATUS_BEYOND_RANGE


def test_a_scan_of_all_sensors_converts_in_one_call(table):
    which = np.arange(8)
    rng, status = table.interpolate(which, RAW[5])  # each sensor's 6 ft reading
    assert np.all(status == 0)
    np.testing.assert_allclose(rng, 6 * 0.3048, atol=1e-9)


@pytest.mark.parametrize("s", range(8))
def test_range_to_raw_inverts_interpolate(table, s):
    ranges = np.linspace(METRES[0], METRES[-1], 2001)
    raw, status = table.range_to_raw(s, ranges)
    assert np.all(status == 0)
    back, _ = table.interpolate(s, raw)
    assert np.max(np.abs(back - ranges)) < 1e-6
    np.testing.assert_allclose(table.range_to_raw(s, METRES)[0], RAW[:, s], atol=1e-6)


def test_range_to_raw_outside_the_table_is_flagged(table):
    raw, status = table.range_to_raw("s2", [0.3, METRES[0], METRES[-1], 4.88])
    assert status.tolist() == [2, 0, 0, 1]
    assert np.isnan(raw[[0, 3]]).all() and raw[1] == pytest.approx(712)


# -- files -------------------------------------------------------------------------------


def test_shipped_files_equal_the_default_table(tmp_path):
    default = default_calibration()
    for name in ("pentax_fig3_21.yaml", "pentax_fig3_21.csv"):
        assert load_calibration(DATA / name) == default
        save_calibration(default, tmp_path / name, distance_unit="ft")
        assert (tmp_path / name).read_text() == (DATA / name).read_text(), "re-run make_tables"


@pytest.mark.parametrize("suffix", [".yaml", ".csv"])
@pytest.mark.parametrize("unit", ["m", "ft"])
def test_round_trip(tmp_path, suffix, unit):
    table = CalibrationTable.from_points(
        {
            "a": [(100, 0.5), (2000.5, 1.25), (9000, 1e-5 + 4.0)],
            "b": [(7, 0.5), (8, 1.25), (9, 4.00001)],
        }
    )
    path = tmp_path / f"t{suffix}"
    save_calibration(table, path, distance_unit=unit)
    back = load_calibration(path)
    assert back.names == ["a", "b"]
    for a, b in zip(table, back, strict=True):
        assert np.array_equal(a.raw, b.raw)
        np.testing.assert_allclose(b.distance_m, a.distance_m, rtol=1e-11, atol=0)
    if unit == "m":
        assert back == table


def test_yaml_non_monotone_names_sensor_row_and_location(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(
        "units: {raw: 500ns, distance: ft}\n"
        "sensors:\n"
        "  - name: s1\n    points: [[158, 1.5], [2682, 2], [5396, 3]]\n"
        "  - name: s2\n    points: [[712, 1.5], [2942, 2], [2900, 3]]\n"
    )
    with pytest.raises(ConfigError) as exc:
        load_calibration(path)
    text = str(exc.value)
    assert f"{path}:6:" in text and "sensor s2" in text and "points[2]" in text
    assert "raw 2900 is not above" in text


def test_yaml_rejects_unknown_units_and_nan(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("units: {raw: 1us}\nsensors:\n  - name: s1\n    points: [[1, .nan], [2, 3]]\n")
    with pytest.raises(ConfigError) as exc:
        load_calibration(path)
    assert f"{path}:1:" in str(exc.value) and f"{path}:4:" in str(exc.value)


def test_csv_bad_row_names_file_and_line(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("distance_m,s1,s2\n0.5,100,200\n\n1.0,300,x\n")
    with pytest.raises(ValueError, match=rf"{path}:4: not a number"):
        load_calibration(path)
    path.write_text("distance_m,s1,s2\n0.5,100,200\n1.0,300\n")
    with pytest.raises(ValueError, match=rf"{path}:3: 2 values, the header has 3"):
        load_calibration(path)


def test_csv_non_monotone_names_sensor_and_line(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("distance_ft,s1,s2\n1.5,100,200\n2,300,400\n3,500,390\n")
    with pytest.raises(ValueError, match=rf"{path}:4: sensor s2: raw 390 is not above"):
        load_calibration(path)


def test_table_checks_order_and_size():
    with pytest.raises(ValueError, match=r"sensor s4: points\[1\]: raw 5 is not above"):
        SensorCalibration("s4", np.array([10.0, 5.0]), np.array([0.5, 1.0]))
    with pytest.raises(ValueError, match=r"points\[2\]: distance 1 m is not above"):
        SensorCalibration("s4", np.array([1.0, 2, 3]), np.array([0.5, 1.0, 1.0]))
    with pytest.raises(ValueError, match="at least 2 points"):
        SensorCalibration("s4", np.array([1.0]), np.array([0.5]))
    with pytest.raises(ValueError, match="finite"):
        SensorCalibration("s4", np.array([1.0, np.inf]), np.array([0.5, 1.0]))


def test_any_sensor_count_and_two_point_tables():
    t = CalibrationTable.from_points({"only": [(100, 1.0), (200, 2.0)]})
    assert len(t) == 1
    assert t.interpolate("only", 150)[0] == pytest.approx(1.5)
    assert t.lookup_table(0, 150)[0] == pytest.approx(1.5)


# -- fitting ------------------------------------------------------------------------------


def test_pav_pools_adjacent_violators():
    assert isotonic_increasing([1, 3, 2, 4]).tolist() == [1, 2.5, 2.5, 4]
    assert isotonic_increasing([5, 4, 3]).tolist() == [4, 4, 4]
    # weights: (3*3 + 1*1) / 4 = 2.5
    assert isotonic_increasing([3, 1], [3, 1]).tolist() == [2.5, 2.5]
    assert isotonic_increasing([1, 2, 3]).tolist() == [1, 2, 3]


def _synthetic_samples(rng: np.random.Generator, n: int = 200, sigma: float = 20.0):
    return {
        f"s{s + 1}": np.column_stack(
            [np.repeat(METRES, n), np.rint(np.repeat(RAW[:, s], n) + rng.normal(0, sigma, 16 * n))]
        )
        for s in range(8)
    }


def test_fit_recovers_fig_3_21_from_noisy_samples():
    """Noise 20 counts, 200 samples per distance: each average has a standard error of
    20 / sqrt(200) = 1.41 counts (rounding to whole counts adds 1/12 count^2, negligible).
    Every one of the 128 averages must be within 5 standard errors (7.1 counts; the chance
    of any exceeding it is ~1e-4), and their RMS error must be about one standard error."""
    fitted = fit_calibration(_synthetic_samples(np.random.default_rng(1994)), METRES)
    se = 20 / math.sqrt(200)
    err = np.array([cal.raw - RAW[:, s] for s, cal in enumerate(fitted)])
    assert fitted.names == [f"s{s}" for s in range(1, 9)]
    assert all(np.array_equal(cal.distance_m, METRES) for cal in fitted)
    assert np.abs(err).max() < 5 * se
    assert 0.75 < np.sqrt(np.mean(err**2)) / se < 1.25


def test_fit_makes_non_monotone_readings_monotone():
    d = np.array([0.5, 1.0, 1.5, 2.0])
    samples = {"s1": np.column_stack([np.repeat(d, 2), [100, 100, 300, 300, 200, 200, 400, 400]])}
    fitted = fit_calibration(samples, d).sensor("s1")
    # 300 and 200 pool to 250, one point at the mean of 1.0 and 1.5 m
    assert fitted.raw.tolist() == [100, 250, 400]
    assert fitted.distance_m.tolist() == [0.5, 1.25, 2.0]


def test_fit_rejects_samples_off_the_grid_and_missing_distances():
    d = np.array([0.5, 1.0])
    with pytest.raises(ValueError, match="sensor s1: sample 1"):
        fit_calibration([np.array([[0.5, 100], [0.75, 200]])], d)
    with pytest.raises(ValueError, match=r"no samples at \[1.0\]"):
        fit_calibration([np.array([[0.5, 100]])], d)


# -- gridfuse calibrate ---------------------------------------------------------------------


def _write_samples(path: Path) -> None:
    samples = _synthetic_samples(np.random.default_rng(7), n=50)
    lines = ["sensor,distance_m,raw"]
    for name, arr in samples.items():
        lines += [f"{name},{float(d)!r},{int(r)}" for d, r in arr]
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("out", ["table.yaml", "table.csv"])
def test_calibrate_command_writes_a_table(tmp_path, capsys, out):
    samples = tmp_path / "samples.csv"
    _write_samples(samples)
    assert calibrate_main([str(samples), "--out", str(tmp_path / out)]) == 0
    assert "s8: 16 points from 800 samples" in capsys.readouterr().out
    table = load_calibration(tmp_path / out)
    err = np.array([cal.raw - RAW[:, s] for s, cal in enumerate(table)])
    assert np.abs(err).max() < 5 * 20 / math.sqrt(50)
    np.testing.assert_allclose(table.sensor("s3").distance_m, METRES, atol=1e-12)


def test_calibrate_command_reports_bad_rows(tmp_path, capsys):
    samples = tmp_path / "samples.csv"
    samples.write_text("sensor,distance_m,raw\ns1,0.5,100\ns1,oops,200\n")
    assert calibrate_main([str(samples), "--out", str(tmp_path / "t.yaml")]) == 1
    assert f"{samples}:3:" in capsys.readouterr().err
    assert calibrate_main([]) == 2  # usage error from argparse
    capsys.readouterr()


def test_read_samples_orders_sensors_naturally(tmp_path):
    path = tmp_path / "s.csv"
    path.write_text("raw,sensor,distance_m\n5,s10,1\n6,s2,1\n")
    assert list(read_samples(path)) == ["s2", "s10"]


@pytest.mark.parametrize("method", ["lookup_table", "interpolate"])
def test_a_whole_scan_at_once_equals_sensor_by_sensor(table, method):
    rng = np.random.default_rng(9)
    for _ in range(300):
        raw = rng.uniform(0.0, 11_000.0, 8)
        raw[rng.uniform(size=8) < 0.1] = np.nan
        got, got_status = table.convert_each(raw, method)
        for s in range(8):
            want, want_status = table.convert(s, np.array([raw[s]]), method)
            assert got_status[s] == want_status[0]
            np.testing.assert_array_equal(got[s : s + 1], want)  # bit-identical, NaN included
    # the table's own points, every sensor at once
    for k in range(len(table.sensor(0).raw)):
        raw = np.array([cal.raw[k] for cal in table])
        np.testing.assert_array_equal(
            table.convert_each(raw, method)[0], [cal.distance_m[k] for cal in table]
        )
