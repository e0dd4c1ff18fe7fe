"""Pentax IR sensor models (thesis 3.4.5, Table 3.1, Appendix C)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from framework.config.errors import ConfigError
from framework.config.loader import load
from plugins.ir_pentax.models import (
    MEASURED_CENTRAL_BIN,
    MEASURED_FIRST_BIN,
    PentaxModelConfig,
    build_pentax_model,
    pentax_segmented_model,
)

# Table 3.1 standard deviations (m) and Appendix C bin counts, near to far
SIGMA_M = {1.5: 0.00695, 3.0: 0.06617, 4.0: 0.12233, 4.8: 0.21942}
BINS = {1.5: 3, 3.0: 5, 4.0: 7, 4.8: 11}


def expected_central(sigma: float, n: int, q: float = 0.1) -> float:
    """Centre-bin mass of N(0, sigma) over n bins of q centred on 0, renormalised."""
    half = lambda w: math.erf(w / (sigma * math.sqrt(2)))  # noqa: E731
    return half(q / 2) / half(n * q / 2)


@pytest.mark.parametrize(
    ("reading", "segment"),
    [(0.3, 0), (1.5, 0), (1.5001, 1), (3.0, 1), (3.0001, 2), (4.0, 2), (4.0001, 3), (9.0, 3)],
)
def test_segment_choice_at_the_bounds(reading, segment):
    assert pentax_segmented_model().segment_for(reading) == segment


@pytest.mark.parametrize(("reading", "n"), [(1.0, 3), (1.5, 3), (2.0, 5), (3.5, 7), (4.5, 11)])
def test_bin_counts_sum_and_centring(reading, n):
    start, masses = pentax_segmented_model().bins_for(reading)
    assert len(masses) == n
    assert masses.sum() == pytest.approx(1.0, abs=1e-12)
    assert start + (n // 2 + 0.5) * 0.1 == pytest.approx(reading)  # centre bin on the reading
    np.testing.assert_allclose(masses, masses[::-1], atol=1e-15)


@pytest.mark.parametrize("at", [1.5, 3.0, 4.0, 4.8])
def test_gaussian_masses_match_the_closed_form(at):
    _, masses = pentax_segmented_model().bins_for(at if at != 4.8 else 4.8)
    assert masses[BINS[at] // 2] == pytest.approx(expected_central(SIGMA_M[at], BINS[at]), abs=1e-9)


def test_rebinned_at_another_grid_step():
    model = pentax_segmented_model(0.05)
    start, masses = model.bins_for(4.8)
    # the window keeps its 1.1 m width: 11 bins of 0.1 m become 23 of 0.05 m (odd: centred)
    assert model.bin_width_m == 0.05 and len(masses) == 23
    assert start == pytest.approx(4.8 - 11.5 * 0.05)
    assert masses[11] == pytest.approx(expected_central(SIGMA_M[4.8], 23, 0.05), abs=1e-9)
    assert [len(model.bins_for(r)[1]) for r in (1.0, 2.0, 3.5)] == [7, 11, 15]


def test_gaussian_against_the_measured_histograms_quoted_in_the_thesis():
    """The thesis quotes masses of its measured (asymmetric) 0.1 m histograms; a Gaussian
    with Table 3.1's sigma does not reproduce them. Centre bin: the Gaussian is more peaked
    at 3 m and flatter at 4 and 4.8 m than the measurements."""
    model = pentax_segmented_model()
    rows = []
    for at in (1.5, 3.0, 4.0, 4.8):
        _, m = model.bins_for(at)
        measured = MEASURED_CENTRAL_BIN.get(at, float("nan"))
        rows.append((at, m[len(m) // 2], measured, m[0], MEASURED_FIRST_BIN[at]))
    print("\nrange  centre: gaussian measured   first: gaussian measured")
    for at, gc, mc, gf, mf in rows:
        print(f"{at:4.1f} m        {gc:.4f}   {mc:.4f}          {gf:.4f}   {mf:.4f}")
    gauss = {at: gc for at, gc, *_ in rows}
    assert gauss[3.0] == pytest.approx(0.5502, abs=5e-4) and gauss[3.0] > 0.4325 + 0.1
    assert gauss[4.0] == pytest.approx(0.3186, abs=5e-4) and gauss[4.0] < 0.3630 - 0.04
    assert gauss[4.8] == pytest.approx(0.1825, abs=5e-4) and gauss[4.8] < 0.2423 - 0.05
    # close range: the measured 48.74 % first bin is a histogram binned with an edge at the
    # reading; the centred Gaussian window leaves the first bin empty
    assert rows[0][3] < 1e-9 and gauss[1.5] > 1 - 1e-9
    edge = 0.5 * (1 + math.erf((1.5 - 1.50014) / (0.00695 * math.sqrt(2))))
    assert edge == pytest.approx(0.4874, abs=0.005)


def test_bias_shifts_the_window_by_minus_the_mean_error():
    plain = pentax_segmented_model().bins_for(3.0)[0]
    biased = pentax_segmented_model(include_bias=True).bins_for(3.0)[0]
    assert biased - plain == pytest.approx(-(3002.21 - 3000) / 1000)
    assert pentax_segmented_model(include_bias=True).bins_for(3.5)[
        0
    ] - pentax_segmented_model().bins_for(3.5)[0] == pytest.approx((4000 - 3997.12) / 1000)


def _load(tmp_path, text: str) -> PentaxModelConfig:
    path = tmp_path / "model.yaml"
    path.write_text(text)
    return load(PentaxModelConfig, path)


def test_yaml_default_is_the_table_3_1_model(tmp_path):
    model = build_pentax_model(_load(tmp_path, "kind: pentax_segments\n"), 0.1)
    ref = pentax_segmented_model()
    for r in (1.0, 2.0, 3.5, 4.5):
        assert np.array_equal(model.bins_for(r)[1], ref.bins_for(r)[1])


def test_yaml_measured_histograms_override(tmp_path):
    cfg = _load(
        tmp_path,
        "kind: pentax_segments\n"
        "segments:\n"
        "  - {upper_m: 1.5, masses: [0.4874, 0.5126], center_bin: 1}\n"
        "  - {upper_m: 3.0, masses: [0.12, 0.2, 0.35, 0.25, 0.08]}\n"
        "  - {masses: [0.1, 0.2, 0.3, 0.4], center_bin: 1, bias_m: 0.01}\n",
    )
    model = build_pentax_model(cfg, 0.1)
    start, m = model.bins_for(1.5)
    assert m.tolist() == [0.4874, 0.5126] and start == pytest.approx(1.5 - 1.5 * 0.1)
    start, m = model.bins_for(2.0)
    assert m.tolist() == [0.12, 0.2, 0.35, 0.25, 0.08] and start == pytest.approx(1.75)
    start, m = model.bins_for(7.0)  # last segment unbounded
    assert m.tolist() == [0.1, 0.2, 0.3, 0.4] and start == pytest.approx(7.01 - 0.15)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("segments:\n  - {masses: [0.5, 0.4]}\n", "sum to 1"),
        ("segments:\n  - {masses: [1.0], center_bin: 2}\n", "center_bin 2 outside"),
        ("segments:\n  - {masses: [1.0]}\n  - {masses: [1.0]}\n", "only the last segment"),
        (
            "segments:\n  - {upper_m: 3, masses: [1.0]}\n  - {upper_m: 2, masses: [1.0]}\n",
            "must increase",
        ),
    ],
)
def test_yaml_errors_are_located(tmp_path, text, message):
    with pytest.raises(ConfigError) as exc:
        _load(tmp_path, "kind: pentax_segments\n" + text)
    assert message in str(exc.value) and f"{tmp_path / 'model.yaml'}:" in str(exc.value)
