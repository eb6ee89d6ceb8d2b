"""ProMP against the paper: Eq. (2) basis, Eq. (3) fit, Eq. (4) marginal, Eqs. (6)-(7)."""

import numpy as np
import pytest

from iprompt_ros.errors import IPrompError, ParameterError, ShapeError
from iprompt_ros.planning.promp import ProMP

from helpers.optional import require

require('hypothesis')
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


def random_prior(rng, n_basis, n_dims=3):
    size = n_basis * n_dims
    a = rng.normal(size=(size, size))
    return ProMP.from_weights(
        n_basis, 0.05, rng.normal(size=size), a @ a.T / size + 1e-3 * np.eye(size), n_dims=n_dims
    )


def demos(rng, n_demos=20, n_steps=60):
    t = np.linspace(0.0, 1.0, n_steps)
    base = np.stack([np.sin(np.pi * t), t ** 2, 0.3 * t], axis=1)
    # Random amounts of a few smooth shapes per dimension: enough variety for Sigma_w to be full
    # rank.
    shapes = np.stack(
        [np.ones_like(t), t, np.sin(np.pi * t), np.sin(2 * np.pi * t), np.cos(3 * np.pi * t), t**3]
    )
    amounts = rng.normal(0.0, 0.05, size=(n_demos, len(shapes), 3))
    return np.broadcast_to(t, (n_demos, n_steps)), base + np.einsum('nkd,ks->nsd', amounts, shapes)


def eq3_weights(promp, phases, trajectory):
    """Eq. (3) written out for one demonstration, per dimension.

    The weights are w = (lambda I + Psi^T Psi)^-1 Psi^T X.
    """
    psi = promp.basis(phases)
    w = np.linalg.inv(promp.reg * np.eye(promp.n_basis) + psi.T @ psi) @ psi.T @ trajectory
    return w.T.reshape(-1)                                  # dimension-major


class TestBasis:
    @given(n_basis=st.integers(1, 30), width=st.floats(1e-4, 5.0), n=st.integers(1, 50))
    def test_rows_are_normalised(self, n_basis, width, n):
        psi = ProMP(n_basis, width).basis(np.linspace(0, 1, n))
        assert psi.shape == (n, n_basis)
        assert np.all(psi >= 0)
        np.testing.assert_allclose(psi.sum(axis=1), 1.0, atol=1e-12)

    def test_is_eq2_normalised(self):
        promp = ProMP(4, 0.02)
        z = np.array([0.0, 0.3, 0.77, 1.0])
        centres = np.linspace(0, 1, 4)
        raw = np.exp(-(z[:, None] - centres) ** 2 / (2 * 0.02))
        np.testing.assert_allclose(
            promp.basis(z), raw / raw.sum(axis=1, keepdims=True), rtol=1e-12
        )

    def test_narrow_basis_still_normalised(self):
        psi = ProMP(5, 1e-6).basis(np.array([0.1, 0.5]))
        assert np.all(np.isfinite(psi))
        np.testing.assert_allclose(psi.sum(axis=1), 1.0)


class TestFit:
    def test_equals_closed_form_eq3(self):
        rng = np.random.default_rng(1)
        phases, trajectories = demos(rng)
        promp = ProMP(6, 0.02, reg=1e-6).fit(phases, trajectories)
        weights = np.array(
            [eq3_weights(promp, phases[i], trajectories[i]) for i in range(len(phases))]
        )
        np.testing.assert_allclose(promp.mean_w, weights.mean(axis=0), atol=1e-10)
        np.testing.assert_allclose(promp.cov_w, np.cov(weights, rowvar=False), atol=1e-10)

    def test_per_demonstration_phases(self):
        rng = np.random.default_rng(2)
        _, trajectories = demos(rng, n_demos=5, n_steps=40)
        phases = np.sort(rng.uniform(0, 1, size=(5, 40)), axis=1)
        promp = ProMP(5, 0.03).fit(phases, trajectories)
        weights = np.array([eq3_weights(promp, phases[i], trajectories[i]) for i in range(5)])
        np.testing.assert_allclose(promp.mean_w, weights.mean(axis=0), atol=1e-9)

    def test_dimension_major_ordering(self):
        phases = np.broadcast_to(np.linspace(0, 1, 30), (2, 30))
        trajectories = np.zeros((2, 30, 3))
        trajectories[:, :, 1] = 1.0                          # only y is non-zero
        promp = ProMP(4, 0.05).fit(phases, trajectories)
        np.testing.assert_allclose(promp.mean_w[:4], 0.0, atol=1e-9)
        np.testing.assert_allclose(promp.mean_w[4:8], 1.0, atol=1e-6)
        np.testing.assert_allclose(promp.mean_w[8:], 0.0, atol=1e-9)

    def test_does_not_change_inputs(self):
        rng = np.random.default_rng(3)
        phases, trajectories = demos(rng)
        trajectories = np.array(trajectories)
        before = trajectories.copy()
        ProMP(5, 0.02).fit(phases, trajectories)
        np.testing.assert_array_equal(trajectories, before)

    def test_mean_of_samples_is_the_mean(self):
        rng = np.random.default_rng(4)
        phases, trajectories = demos(rng, n_demos=30)
        promp = ProMP(6, 0.02, reg=1e-6).fit(phases, trajectories)
        z = np.linspace(0, 1, 25)
        samples = promp.sample(z, 4000, rng)
        assert samples.shape == (4000, 25, 3)
        std = np.sqrt(np.einsum('ndd->nd', promp.cov(z) - promp.obs_cov))
        assert np.all(
            np.abs(samples.mean(axis=0) - promp.mean(z)) <= 5 * std / np.sqrt(4000) + 1e-9
        )
        np.testing.assert_allclose(
            np.einsum('sni,snj->nij', samples - promp.mean(z), samples - promp.mean(z)) / 4000,
            promp.cov(z) - promp.obs_cov,
            atol=3 * std.max() ** 2 / 10,
        )


class TestCondition:
    def test_batched_equals_sequential_and_direct_equations(self):
        rng = np.random.default_rng(5)
        prior = random_prior(rng, 5)
        phases = np.array([0.0, 0.3, 0.6, 1.0])
        points = rng.normal(size=(4, 3))
        batched = prior.condition(phases, points, 1e-4)
        sequential = prior
        for z, x in zip(phases, points):
            sequential = sequential.condition(np.array([z]), x[None], 1e-4)
        np.testing.assert_allclose(batched.mean_w, sequential.mean_w, atol=1e-8)
        np.testing.assert_allclose(batched.cov_w, sequential.cov_w, atol=1e-10)
        # Eqs. (6)-(7) evaluated directly, one via-point at a time with an explicit inverse.
        mean, cov = prior.mean_w.copy(), prior.cov_w.copy()
        for z, x in zip(phases, points):
            psi = prior.observation_matrix(np.array([z])).T             # (D, n_dims)
            gain = cov @ psi @ np.linalg.inv(1e-4 * np.eye(3) + psi.T @ cov @ psi)
            mean = mean + gain @ (x - psi.T @ mean)
            cov = cov - gain @ psi.T @ cov
        np.testing.assert_allclose(batched.mean_w, mean, atol=1e-8)
        np.testing.assert_allclose(batched.cov_w, cov, atol=1e-10)

    @settings(max_examples=40, deadline=None)
    @given(seed=st.integers(0, 10**6), m=st.integers(1, 4), n_basis=st.integers(4, 8))
    def test_property_batched_equals_sequential(self, seed, m, n_basis):
        rng = np.random.default_rng(seed)
        prior = random_prior(rng, n_basis)
        phases = rng.uniform(0, 1, m)
        points = rng.normal(size=(m, 3))
        covs = np.array([np.diag(rng.uniform(1e-4, 1e-2, 3)) for _ in range(m)])
        batched = prior.condition(phases, points, covs)
        sequential = prior
        for i in range(m):
            sequential = sequential.condition(phases[i:i + 1], points[i:i + 1], covs[i])
        np.testing.assert_allclose(batched.mean_w, sequential.mean_w, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(batched.cov_w, sequential.cov_w, rtol=1e-6, atol=1e-9)

    def test_mean_passes_through_via_points_and_variance_shrinks(self):
        rng = np.random.default_rng(6)
        phases, trajectories = demos(rng, n_demos=30)
        promp = ProMP(6, 0.02, reg=1e-9).fit(phases, trajectories)
        via_phases = np.array([0.0, 0.4, 0.7, 1.0])
        via = promp.mean(via_phases) + rng.normal(0, 0.05, size=(4, 3))
        conditioned = promp.condition(via_phases, via, 1e-8)
        assert np.max(np.linalg.norm(conditioned.mean(via_phases) - via, axis=1)) < 1e-4
        before = np.einsum('ndd->nd', promp.cov(via_phases) - promp.obs_cov)
        after = np.einsum('ndd->nd', conditioned.cov(via_phases) - conditioned.obs_cov)
        assert np.all(after < before)
        assert np.all(after < 1e-7)

    @settings(max_examples=40, deadline=None)
    @given(seed=st.integers(0, 10**6), m=st.integers(1, 5), n=st.integers(1, 30))
    def test_shapes_symmetry_and_psd(self, seed, m, n):
        rng = np.random.default_rng(seed)
        prior = random_prior(rng, 6)
        conditioned = prior.condition(rng.uniform(0, 1, m), rng.normal(size=(m, 3)), 1e-6)
        z = np.linspace(0, 1, n)
        assert conditioned.mean(z).shape == (n, 3)
        cov = conditioned.cov(z)
        assert cov.shape == (n, 3, 3)
        np.testing.assert_allclose(cov, cov.transpose(0, 2, 1), atol=1e-12)
        np.testing.assert_allclose(conditioned.cov_w, conditioned.cov_w.T, atol=1e-12)
        assert np.linalg.eigvalsh(conditioned.cov_w).min() > -1e-9
        assert np.linalg.eigvalsh(cov).min() > -1e-9

    def test_returns_new_promp_and_leaves_arguments_alone(self):
        rng = np.random.default_rng(7)
        prior = random_prior(rng, 4)
        mean_before, cov_before = prior.mean_w.copy(), prior.cov_w.copy()
        points = rng.normal(size=(2, 3))
        points_before = points.copy()
        conditioned = prior.condition(np.array([0.2, 0.8]), points, 1e-6)
        assert conditioned is not prior
        np.testing.assert_array_equal(prior.mean_w, mean_before)
        np.testing.assert_array_equal(prior.cov_w, cov_before)
        np.testing.assert_array_equal(points, points_before)

    def test_covariance_forms_agree(self):
        rng = np.random.default_rng(8)
        prior = random_prior(rng, 5)
        phases, points = np.array([0.1, 0.9]), rng.normal(size=(2, 3))
        scalar = prior.condition(phases, points, 1e-5)
        per_point = prior.condition(phases, points, np.array([1e-5, 1e-5]))
        matrix = prior.condition(phases, points, 1e-5 * np.eye(3))
        stacked = prior.condition(phases, points, np.stack([1e-5 * np.eye(3)] * 2))
        for other in (per_point, matrix, stacked):
            np.testing.assert_allclose(other.mean_w, scalar.mean_w, atol=1e-10)
            np.testing.assert_allclose(other.cov_w, scalar.cov_w, atol=1e-12)


class TestBadInput:
    @pytest.mark.parametrize(
        'kwargs',
        [
            dict(n_basis=0, width=0.1),
            dict(n_basis=3, width=0.0),
            dict(n_basis=3, width=-1.0),
            dict(n_basis=3, width=float('nan')),
            dict(n_basis=2.5, width=0.1),
            dict(n_basis=3, width=0.1, reg=-1.0),
        ],
    )
    def test_bad_parameters(self, kwargs):
        with pytest.raises(ParameterError):
            ProMP(**kwargs)

    def test_fit_shape_mismatch(self):
        with pytest.raises(ShapeError, match='trajectories must have shape'):
            ProMP(4, 0.05).fit(np.zeros((3, 10)), np.zeros((3, 11, 3)))

    def test_fit_nan(self):
        trajectories = np.zeros((2, 10, 3))
        trajectories[1, 4, 2] = np.nan
        with pytest.raises(IPrompError, match='NaN'):
            ProMP(4, 0.05).fit(np.broadcast_to(np.linspace(0, 1, 10), (2, 10)), trajectories)

    def test_phases_outside_unit_interval(self):
        with pytest.raises(ParameterError, match=r'\[0, 1\]'):
            ProMP(4, 0.05).mean(np.array([0.0, 1.5]))

    @pytest.mark.parametrize('phases, points, cov', [
        (np.array([0.5]), np.zeros((2, 3)), 1e-6),
        (np.array([0.5]), np.zeros((1, 2)), 1e-6),
        (np.array([0.5]), np.zeros((1, 3)), np.eye(2)),
        (np.array([[0.5]]), np.zeros((1, 3)), 1e-6)])
    def test_condition_shapes(self, phases, points, cov):
        with pytest.raises(ShapeError):
            random_prior(np.random.default_rng(0), 4).condition(phases, points, cov)

    @pytest.mark.parametrize('cov', [0.0, -1e-6, float('nan'), -np.eye(3)])
    def test_condition_bad_covariance(self, cov):
        with pytest.raises(IPrompError):
            random_prior(np.random.default_rng(0), 4).condition(
                np.array([0.5]), np.zeros((1, 3)), cov
            )

    def test_condition_nan_position(self):
        with pytest.raises(IPrompError, match='positions'):
            random_prior(np.random.default_rng(0), 4).condition(
                np.array([0.5]), np.full((1, 3), np.inf), 1e-6
            )


def test_prepared_conditioning_is_conditioning():
    rng = np.random.default_rng(9)
    prior = random_prior(rng, 5)
    phases, points = np.array([0.0, 0.5, 1.0]), rng.normal(size=(3, 3))
    prepared = prior.prepare_condition(phases, np.array([1e-6, 1e-4, 1e-6]))
    direct = prior.condition(phases, points, np.array([1e-6, 1e-4, 1e-6]))
    applied = prepared.apply(prior, points)
    np.testing.assert_array_equal(applied.mean_w, direct.mean_w)
    np.testing.assert_array_equal(applied.cov_w, direct.cov_w)
    other = random_prior(np.random.default_rng(10), 5)
    with pytest.raises(IPrompError, match='another Sigma_w'):
        prepared.apply(other, points)
    with pytest.raises(ShapeError):
        prepared.apply(prior, points[:2])
