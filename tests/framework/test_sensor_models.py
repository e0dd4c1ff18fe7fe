"""Range sensor models: window placement, masses, segmentation, batching."""

from __future__ import annotations

import numpy as np
import pytest

from framework.sensor_model_config import (
    GaussianModelConfig,
    HistogramModelConfig,
    SegmentedModelConfig,
    build_sensor_model,
)
from framework.sensor_models import (
    GaussianRangeModel,
    HistogramRangeModel,
    SegmentedRangeModel,
)

CYLINDER = [0.01, 0.04, 0.1, 0.2, 0.3, 0.2, 0.1, 0.04, 0.01]


def test_histogram_centre_bin_is_centred_on_the_reading():
    m = HistogramRangeModel(CYLINDER, 0.1)
    start, masses = m.bins_for(1.0)
    assert start == pytest.approx(0.55)  # centre of bin 4 at 0.55 + 4.5 * 0.1 = 1.0
    assert masses.tolist() == CYLINDER


def test_histogram_rejects_masses_not_summing_to_one():
    with pytest.raises(ValueError, match="sum to 1"):
        HistogramRangeModel([0.5, 0.4], 0.1)


def test_gaussian_window_is_symmetric_and_normalised():
    m = GaussianRangeModel(0.15, 0.1)
    start, masses = m.bins_for(2.5)
    assert masses.sum() == pytest.approx(1.0)
    assert np.allclose(masses, masses[::-1])
    n = len(masses)
    assert n % 2 == 1 and start + (n // 2 + 0.5) * 0.1 == pytest.approx(2.5)
    # +-3 sigma = 0.45 m covers 4.5 bins on each side of the centre bin's half-width
    assert n == 9


def test_gaussian_sigma_grows_with_range_and_zero_sigma_is_ideal():
    m = GaussianRangeModel(0.01, 0.1, sigma_per_m2=0.01)
    assert len(m.bins_for(4.0)[1]) > len(m.bins_for(1.0)[1])
    start, masses = GaussianRangeModel(0.0, 0.1).bins_for(1.0)
    assert masses.tolist() == [1.0] and start == pytest.approx(0.95)


def test_segmented_picks_the_model_by_range_interval():
    near = HistogramRangeModel([0.25, 0.5, 0.25], 0.1)
    far = HistogramRangeModel([0.1, 0.2, 0.4, 0.2, 0.1], 0.1)
    seg = SegmentedRangeModel([1.5, 3.0], [near, far])
    assert seg.segment_for(1.5) == 0 and seg.segment_for(1.51) == 1
    assert seg.segment_for(9.0) == 1
    assert len(seg.bins_for(1.0)[1]) == 3 and len(seg.bins_for(2.0)[1]) == 5
    with pytest.raises(ValueError, match="increase"):
        SegmentedRangeModel([3.0, 1.5], [near, far])


def test_windows_batch_pads_and_clips_behind_the_sensor():
    near = HistogramRangeModel([0.25, 0.5, 0.25], 0.1)
    far = HistogramRangeModel([0.1, 0.2, 0.4, 0.2, 0.1], 0.1)
    win = SegmentedRangeModel([1.5, 3.0], [near, far]).windows(np.array([1.0, 2.0, 0.05]))
    assert win.masses.shape == (3, 5)
    assert win.n_bins.tolist() == [3, 5, 2]
    assert win.masses[0, 3:].tolist() == [0.0, 0.0]
    # reading 0.05 m: the first bin [-0.1, 0.0) lies behind the sensor and is dropped
    assert win.window_start_m[2] == pytest.approx(0.0)
    assert win.masses[2, :2].sum() == pytest.approx(1.0)
    assert win.masses[2, :2] == pytest.approx([2 / 3, 1 / 3])


def test_configs_build_models_with_the_grid_step_as_default_q():
    h = build_sensor_model(HistogramModelConfig(kind="histogram", masses=CYLINDER), 0.1)
    assert h.bin_width_m == 0.1
    g = build_sensor_model(GaussianModelConfig(kind="gaussian", sigma_m=0.1, bin_width_m=0.05), 0.1)
    assert g.bin_width_m == 0.05
    seg = SegmentedModelConfig.model_validate(
        {
            "kind": "segmented",
            "segments": [
                {"upper_m": 1.5, "model": {"kind": "histogram", "masses": [0.5, 0.5]}},
                {"upper_m": 3.0, "model": {"kind": "gaussian", "sigma_m": 0.07}},
            ],
        }
    )
    model = build_sensor_model(seg, 0.1)
    assert isinstance(model, SegmentedRangeModel) and model.upper_m == [1.5, 3.0]


def _one_by_one(model, ranges):
    """Windows the slow way: one ``bins_for`` and clip per reading."""
    from framework.sensor_models import _clip_at_sensor, _stack

    rows = [_clip_at_sensor(*model.bins_for(float(r)), model.bin_width_m) for r in ranges]
    return _stack(rows, model.bin_width_m)


def test_bulk_windows_equal_the_per_reading_windows():
    from framework.sensor_models import (
        GaussianRangeModel,
        HistogramRangeModel,
        SegmentedRangeModel,
    )
    from plugins.ir_pentax.models import pentax_segmented_model

    rng = np.random.default_rng(4)
    ranges = np.concatenate([rng.uniform(0.0, 6.0, 400), [0.0, 0.01, 0.05, 0.149, 1.5, 3.0, 4.0]])
    models = [
        HistogramRangeModel([0.1, 0.2, 0.4, 0.2, 0.1], 0.1, bias_m=0.03),
        HistogramRangeModel([0.5, 0.3, 0.2], 0.05, center_bin=0),
        GaussianRangeModel(0.02, 0.1),
        GaussianRangeModel(0.0, 0.1),
        GaussianRangeModel(0.01, 0.1, sigma_per_m2=0.005),  # sigma varies: per reading
        pentax_segmented_model(0.1),
        SegmentedRangeModel(
            [1.0, 2.0], [GaussianRangeModel(0.05, 0.1), HistogramRangeModel([0.25, 0.5, 0.25], 0.1)]
        ),
    ]
    for model in models:
        bulk, slow = model.windows(ranges), _one_by_one(model, ranges)
        np.testing.assert_array_equal(bulk.n_bins, slow.n_bins)
        np.testing.assert_allclose(bulk.window_start_m, slow.window_start_m, rtol=0, atol=1e-12)
        width = max(bulk.masses.shape[1], slow.masses.shape[1])
        a, b = (np.pad(m, ((0, 0), (0, width - m.shape[1]))) for m in (bulk.masses, slow.masses))
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    assert (models[0].windows(ranges).window_start_m >= 0).all()  # clipped at the sensor


def test_segmented_table_path_equals_the_per_segment_path_exactly():
    from framework.sensor_models import GaussianRangeModel, HistogramRangeModel, SegmentedRangeModel
    from plugins.ir_pentax.models import pentax_segmented_model

    rng = np.random.default_rng(7)
    ranges = np.concatenate([rng.uniform(0.0, 6.0, 300), [0.0, 0.02, 0.1, 1.5, 3.0, 4.0, 9.0]])
    models = [
        pentax_segmented_model(0.1),
        pentax_segmented_model(0.05, include_bias=True),
        SegmentedRangeModel(
            [1.0, 2.0],
            [GaussianRangeModel(0.05, 0.1), HistogramRangeModel([0.25, 0.5, 0.25], 0.1, 0, 0.02)],
        ),
    ]
    for model in models:
        r = ranges.copy()
        seg = np.minimum(np.searchsorted(model.upper_m, r), len(model.models) - 1)
        fast, slow = model.windows(r), model._windows_by_segment(r, seg)
        for field in ("window_start_m", "masses", "n_bins"):
            np.testing.assert_array_equal(getattr(fast, field), getattr(slow, field))
        near = r[(r > 0.5) & (r <= model.upper_m[0])]  # segment 0 only
        assert model.windows(near).masses.shape[1] == len(model.models[0].bins_for(0.7)[1])


# -- surface windows (fusion.inverse_model: surface) ---------------------------------------

FIVE = [0.1, 0.2, 0.4, 0.2, 0.1]


def test_surface_windows_end_with_the_readings_bin_which_starts_at_the_reading():
    model = HistogramRangeModel(FIVE, 0.1)
    r = np.array([1.0, 2.03])
    cut = model.surface_windows(r, renormalisation=0.0)
    np.testing.assert_array_equal(cut.n_bins, [3, 3])  # bins 0-2 of 5: up to the reading's
    # the reading's bin (index 2) now starts at the reading: the window moved half a bin
    np.testing.assert_allclose(cut.window_start_m + 2 * 0.1, r)
    np.testing.assert_allclose(cut.masses[:, :3], [FIVE[:3]] * 2)
    assert not cut.masses[:, 3:].any()
    assert model.windows(r).n_bins.tolist() == [5, 5]  # the model's own windows: whole


def test_surface_windows_renormalise_by_the_kept_mass_to_the_power():
    model = HistogramRangeModel(FIVE, 0.1)
    kept = 0.7  # 0.1 + 0.2 + 0.4
    full = model.surface_windows(np.array([1.5]), renormalisation=1.0)
    assert full.masses[0].sum() == pytest.approx(1.0)
    half = model.surface_windows(np.array([1.5]), renormalisation=0.5)
    np.testing.assert_allclose(half.masses[0, :3], np.array(FIVE[:3]) / kept**0.5)
    with pytest.raises(ValueError, match="renormalisation"):
        model.surface_windows(np.array([1.5]), renormalisation=1.5)


def test_surface_windows_near_the_sensor_keep_the_readings_own_bin():
    # a reading nearer than half a window: the model clips the window at the sensor; the
    # cut must still end with the bin centred on the reading (0.4), whatever was dropped
    model = HistogramRangeModel(FIVE, 0.1)
    for r, kept in ((0.19, [0.1, 0.2, 0.4]), (0.12, [0.2, 0.4]), (0.04, [0.4]), (0.5, FIVE[:3])):
        cut = model.surface_windows(np.array([r]), renormalisation=0.0)
        n = int(cut.n_bins[0])
        masses = (
            cut.masses[0, :n]
            * model.windows(np.array([r])).masses[0, :n].sum()
            / (cut.masses[0, :n].sum())
        )  # the clip renormalised the window's masses: compare their proportions
        np.testing.assert_allclose(masses / masses[-1], np.array(kept) / kept[-1], err_msg=r)
        assert cut.window_start_m[0] >= 0.0


def test_surface_windows_keep_the_models_bias():
    # a model whose window is centred on the reading plus a bias: the reading's bin starts
    # at the corrected reading, not at the raw one
    for bias in (-0.04, 0.0, 0.04):
        model = HistogramRangeModel(FIVE, 0.1, bias_m=bias)
        cut = model.surface_windows(np.array([1.0]), renormalisation=0.0)
        assert cut.n_bins[0] == 3
        assert cut.window_start_m[0] + 2 * 0.1 == pytest.approx(1.0 + bias)


def test_surface_windows_keep_the_nearest_bin_of_a_reading_outside_its_window():
    # biases of three bins put the reading before or behind its whole window
    before = HistogramRangeModel([0.5, 0.5], 0.1, bias_m=0.3).surface_windows(np.array([1.0]))
    behind = HistogramRangeModel([0.5, 0.5], 0.1, bias_m=-0.3).surface_windows(np.array([1.0]))
    assert before.n_bins[0] == 1 and behind.n_bins[0] == 2
