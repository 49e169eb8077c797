"""The observer's published covariance (issue 10, point 3): the five local channels of P are
every entry a bilinear element couples, so the variance and its gradient computed from them
equal the full covariance's to round-off, for a dense and a reduced (low-rank) P."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose

from hazard_core.covariance import (
    DenseCovariance,
    ElementCovariance,
    LowRankCovariance,
    local_covariance,
)
from hazard_core.errors import HazardCoreError
from hazard_core.galerkin import Discretization


def _views(make_scenario: Callable[..., Any], rng: np.random.Generator) -> tuple[Any, ...]:
    scn = make_scenario({})
    disc = Discretization(scn)
    n = disc.n
    G = rng.standard_normal((n, n))
    dense = DenseCovariance(disc.mesh, G @ G.T / n, disc.M)
    W = rng.standard_normal((n, 6))
    L = rng.standard_normal((6, 6))
    Pi = np.diag(rng.uniform(0.1, 1.0, n))
    low = LowRankCovariance(disc.mesh, disc.gram, Pi, W, L @ L.T)
    return disc, dense, low


@pytest.mark.parametrize("which", ["dense", "low_rank"])
def test_the_element_view_equals_the_full_covariance(make_scenario: Callable[..., Any],
                                                     rng: np.random.Generator,
                                                     which: str) -> None:
    disc, dense, low = _views(make_scenario, rng)
    full = dense if which == "dense" else low
    local = local_covariance(full)
    view = ElementCovariance(disc.mesh, local)
    assert_allclose(view.variance_field(), full.variance_field(), rtol=1e-13, atol=1e-14)
    pts = rng.uniform(0.0, 1.0, (200, 2))
    pts[:4] = [[0.0, 0.0], [1.0, 1.0], [0.5, 1.0], [1.0, 0.25]]  # corners and edges
    for x, y in pts:
        assert view.variance_at(x, y) == pytest.approx(full.variance_at(x, y), rel=1e-12,
                                                       abs=1e-14)
        assert_allclose(view.variance_gradient_at(x, y), full.variance_gradient_at(x, y),
                        rtol=1e-11, atol=1e-12)


def test_the_element_view_refuses_the_gain_measures_and_a_wrong_shape(
        make_scenario: Callable[..., Any], rng: np.random.Generator) -> None:
    disc, dense, _ = _views(make_scenario, rng)
    view = ElementCovariance(disc.mesh, local_covariance(dense))
    with pytest.raises(HazardCoreError, match="information 'variance'"):
        view.gain_at(0.5, 0.5, 0.01)
    with pytest.raises(ValueError, match="expected"):
        ElementCovariance(disc.mesh, np.zeros((5, 3, 3)))
