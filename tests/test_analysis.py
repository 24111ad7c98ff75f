"""Domain-size analysis on constructed fields with known answers."""

import numpy as np
import pytest

from fem_drum.analysis import (
    axial_line,
    band_count,
    domain_lengths,
    mean_domain_length,
    structure_factor,
)

L = 16.0
Y = np.linspace(0.0, L, 161)  # includes the periodic end point


def square_wave(intervals):
    """+0.5 inside the given [start, end) intervals (mod L), −0.5 elsewhere, with the
    zero crossings exactly at the interval ends (linear ramps of width 0.2)."""
    p = np.full(Y.shape, -0.5)
    for a, b in intervals:
        for shift in (-L, 0.0, L):
            inside = (Y >= a + shift + 0.1) & (Y <= b + shift - 0.1)
            p[inside] = 0.5
            for c, sign in ((a + shift, 1), (b + shift, -1)):
                ramp = np.abs(Y - c) < 0.1
                p[ramp] = sign * 5.0 * (Y[ramp] - c)
    return p


def test_domain_lengths_with_wrap_around():
    p = square_wave([(2.0, 5.0), (8.0, 12.0), (14.0, 17.0)])  # the last wraps to y = 1
    lengths = np.sort(domain_lengths(Y, p, L))
    np.testing.assert_allclose(lengths, [3.0, 3.0, 4.0], atol=1e-9)
    assert mean_domain_length(Y, p, L) == pytest.approx(10.0 / 3.0, abs=1e-9)
    assert band_count(p) == 3


def test_no_sign_change():
    assert list(domain_lengths(Y, np.full(Y.shape, 0.3), L)) == [L]
    assert domain_lengths(Y, np.full(Y.shape, -0.3), L).size == 0
    assert np.isnan(mean_domain_length(Y, np.full(Y.shape, -0.3), L))
    assert band_count(np.full(Y.shape, 0.3)) == 0


def test_structure_factor_length_of_a_cosine():
    y = np.linspace(0.0, L, 128, endpoint=False)
    k, S, length = structure_factor(0.2 + np.cos(2 * np.pi * 4 * y / L), L)
    assert k[np.argmax(S)] == pytest.approx(2 * np.pi * 4 / L)
    assert length == pytest.approx(L / 4, rel=1e-9)


def test_axial_line_interpolates_between_columns():
    x = np.linspace(-4.0, 4.0, 9)
    grid = np.outer(x, np.ones(5))  # ψ = x
    np.testing.assert_allclose(axial_line(x, Y[:5], grid, 2.5), 2.5)
    np.testing.assert_allclose(axial_line(x, Y[:5], grid, 4.0), 4.0)
    with pytest.raises(ValueError, match="outside"):
        axial_line(x, Y[:5], grid, 4.5)
