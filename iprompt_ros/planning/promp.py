"""Probabilistic Movement Primitives (Sect. III, Eqs. (1)-(7)), all dimensions at once.

A trajectory X_t (n_dims) is modelled as ``X_t = Psi_t^T w + eps_x`` with ``w ~ N(mu_w, Sigma_w)``
and ``eps_x ~ N(0, Sigma_x)``. Psi_t is block diagonal: the same normalised Gaussian basis
``psi_k(z) = exp(-(z - c_k)^2 / (2 h))`` (Eq. (2)) for every dimension, so the weight vector is
ordered dimension-major: all ``n_basis`` weights of x, then those of y, then z.

Unlike a per-axis copy of 1-D code, every operation here works on the joint weight distribution, so
the x, y and z weights keep the correlations the demonstrations show, and one conditioning step
takes all via-points together (the batched form of Eqs. (6)-(7)).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.linalg.lapack import dposv

from iprompt_ros.errors import IPrompError, ParameterError, ShapeError


def _finite(name: str, array: np.ndarray) -> np.ndarray:
    # NaN and infinities survive a sum (inf - inf is NaN): one reduction checks every element.
    if not np.isfinite(array.sum()):
        raise IPrompError(f'{name} holds NaN or infinite values')
    return array


def _phases(name: str, phases: np.ndarray, ndim: int = 1) -> np.ndarray:
    array = np.asarray(phases, dtype=float)
    if ndim == 1 and array.ndim == 0:
        array = array.reshape(1)
    if array.ndim != ndim:
        raise ShapeError(f'{name} must have {ndim} dimension(s), got shape {array.shape}')
    if array.size:
        low, high = array.min(), array.max()
        # NaN fails both comparisons, infinities the range: one pass checks both.
        if not (low >= -1e-9 and high <= 1.0 + 1e-9):
            raise ParameterError(f'{name} must be finite and lie in [0, 1], got [{low}, {high}]')
    return array


@lru_cache(maxsize=256)
def _basis(n_basis: int, width: float, phases: bytes) -> np.ndarray:
    z = np.frombuffer(phases)
    centres = np.linspace(0.0, 1.0, n_basis)
    # Subtracting the row maximum before exp keeps the normalisation exact for narrow widths.
    exponent = -((z[:, None] - centres[None, :]) ** 2) / (2.0 * width)
    values = np.exp(exponent - exponent.max(axis=1, keepdims=True))
    values /= values.sum(axis=1, keepdims=True)
    values.setflags(write=False)
    return values


@lru_cache(maxsize=256)
def _basis_outer(n_basis: int, width: float, phases: bytes) -> np.ndarray:
    psi = _basis(n_basis, width, phases)
    outer = (psi[:, :, None] * psi[:, None, :]).reshape(len(psi), n_basis * n_basis)
    outer.setflags(write=False)
    return outer


@lru_cache(maxsize=256)
def _block_basis(n_basis: int, width: float, n_dims: int, phases: bytes) -> np.ndarray:
    psi = _basis(n_basis, width, phases)
    h = np.zeros((len(psi), n_dims, n_dims, n_basis))
    dims = np.arange(n_dims)
    h[:, dims, dims, :] = psi[:, None, :]
    h = h.reshape(len(psi), n_dims, n_dims * n_basis)
    h.setflags(write=False)
    return h


def clear_basis_caches() -> None:
    """Forget the cached basis matrices.

    A planner with new sample grids (other ``promp.n_steps``, other basis counts) makes new
    entries, and up to 256 of another grid's each would stay resident.
    """
    for cached in (_basis, _basis_outer, _block_basis):
        cached.cache_clear()


class Conditioning:
    """Eqs. (6)-(7) prepared for fixed via-point phases, Sigma_x* and prior Sigma_w.

    See :meth:`ProMP.prepare_condition`.

    Attributes
    ----------
    prior_cov : array, shape (D, D)
        The Sigma_w it was prepared for; :meth:`apply` refuses a ProMP with another one.
    observation : array, shape (m * n_dims, D)
        H, the stacked Psi_t^T of the via-points.
    gain : array, shape (D, m * n_dims)
        K = Sigma_w H^T (Sigma_x* + H Sigma_w H^T)^-1.
    cov_w : array, shape (D, D)
        Sigma_w*, the conditioned covariance.
    """

    def __init__(
        self,
        prior_cov: np.ndarray,
        observation: np.ndarray,
        gain: np.ndarray,
        cov_w: np.ndarray,
        n_points: int,
    ) -> None:
        self.prior_cov, self.observation, self.gain, self.cov_w = (
            prior_cov,
            observation,
            gain,
            cov_w,
        )
        self.n_points = n_points

    def apply(self, promp: 'ProMP', positions: np.ndarray) -> 'ProMP':
        """``promp`` conditioned on ``positions (m, n_dims)`` at the prepared phases.

        The mean follows Eq. (6).
        """
        if promp.cov_w is not self.prior_cov and not np.array_equal(promp.cov_w, self.prior_cov):
            raise IPrompError('this conditioning was prepared for another Sigma_w')
        y = _finite('positions', np.asarray(positions, dtype=float))
        if y.shape != (self.n_points, promp.n_dims):
            raise ShapeError(
                f'positions must have shape ({self.n_points}, {promp.n_dims}), got {y.shape}'
            )
        mean_w = promp.mean_w + self.gain @ (y.reshape(-1) - self.observation @ promp.mean_w)
        return promp.copy_with(mean_w, self.cov_w)


class ProMP:
    """A ProMP over phase z in [0, 1].

    Parameters
    ----------
    n_basis : int
        Number of Gaussian basis functions per dimension (k of Eq. (2)), centred evenly on [0, 1].
    width : float
        h of Eq. (2), in phase units squared; must be positive.
    n_dims : int
        Dimensions of the modelled trajectory (3 for a Cartesian path).
    reg : float
        lambda of Eq. (3), the ridge term of the per-demonstration weight fit.

    Attributes
    ----------
    mean_w : array, shape (n_dims * n_basis,)
        mu_w, dimension-major.
    cov_w : array, shape (n_dims * n_basis, n_dims * n_basis)
        Sigma_w.
    obs_cov : array, shape (n_dims, n_dims)
        Sigma_x of Eq. (1), the residual covariance of the fit (zero before ``fit``).
    """

    def __init__(self, n_basis: int, width: float, n_dims: int = 3, reg: float = 1e-9) -> None:
        if isinstance(n_basis, bool) or int(n_basis) != n_basis or n_basis < 1:
            raise ParameterError(f'n_basis must be a positive integer, got {n_basis!r}')
        if not (np.isfinite(width) and width > 0):
            raise ParameterError(f'width h must be positive and finite, got {width!r}')
        if isinstance(n_dims, bool) or int(n_dims) != n_dims or n_dims < 1:
            raise ParameterError(f'n_dims must be a positive integer, got {n_dims!r}')
        if not (np.isfinite(reg) and reg >= 0):
            raise ParameterError(f'reg (lambda) must be >= 0 and finite, got {reg!r}')
        self.n_basis = int(n_basis)
        self.width = float(width)
        self.n_dims = int(n_dims)
        self.reg = float(reg)
        size = self.n_dims * self.n_basis
        self.mean_w = np.zeros(size)
        self.cov_w = np.zeros((size, size))
        self.obs_cov = np.zeros((self.n_dims, self.n_dims))

    # -- basis ------------------------------------------------------------------------------------
    def basis(self, phases: np.ndarray) -> np.ndarray:
        """Normalised Gaussian basis, Eq. (2), at ``phases (n,)`` in [0, 1], shape (n, n_basis).

        The result is read-only: it is cached, since planners evaluate the same phase grids every
        time.
        """
        z = _phases('phases', phases)
        return _basis(self.n_basis, self.width, z.tobytes())

    def _block(self, phases: np.ndarray) -> np.ndarray:
        """Psi_t^T for each phase: block diagonal, shape (n, n_dims, n_dims * n_basis), cached."""
        z = _phases('phases', phases)
        return _block_basis(self.n_basis, self.width, self.n_dims, z.tobytes())

    def _weights(self, w: np.ndarray) -> np.ndarray:
        """Weight vector(s) (..., n_dims * n_basis) as (..., n_dims, n_basis)."""
        return w.reshape(w.shape[:-1] + (self.n_dims, self.n_basis))

    # -- learning ---------------------------------------------------------------------------------
    def fit(self, phases: np.ndarray, trajectories: np.ndarray) -> 'ProMP':
        """Learn mu_w, Sigma_w and Sigma_x from demonstrations; returns ``self``.

        Each demonstration's weights are ``w = (lambda I + Psi^T Psi)^-1 Psi^T X`` (Eq. (3)), then
        mu_w and Sigma_w are their sample mean and covariance.

        Parameters
        ----------
        phases : array, shape (n_demos, n_steps)
            Phase of every sample of every demonstration.
        trajectories : array, shape (n_demos, n_steps, n_dims)
        """
        z = _phases('phases', phases, ndim=2)
        x = _finite('trajectories', np.asarray(trajectories, dtype=float))
        n_demos, n_steps = z.shape
        if x.shape != (n_demos, n_steps, self.n_dims):
            raise ShapeError(
                f'trajectories must have shape ({n_demos}, {n_steps}, {self.n_dims}) to '
                f'match phases {z.shape}, got {x.shape}'
            )
        if n_steps < 1 or n_demos < 1:
            raise ShapeError('fit needs at least one demonstration with one sample')
        ridge = self.reg * np.eye(self.n_basis)
        if np.all(z == z[0]):
            # One solve serves every demonstration when they share their phases (the usual case).
            psi = self.basis(z[0])
            rhs = psi.T @ x.transpose(1, 0, 2).reshape(n_steps, n_demos * self.n_dims)
            # (n_basis, n_demos * n_dims)
            solved = np.linalg.solve(ridge + psi.T @ psi, rhs)
            weights = solved.reshape(self.n_basis, n_demos, self.n_dims).transpose(1, 2, 0)
            fitted = psi @ weights.transpose(0, 2, 1)
        else:
            weights = np.empty((n_demos, self.n_dims, self.n_basis))
            fitted = np.empty_like(x)
            for i in range(n_demos):
                psi = self.basis(z[i])
                weights[i] = np.linalg.solve(ridge + psi.T @ psi, psi.T @ x[i]).T
                fitted[i] = psi @ weights[i].T
        flat = weights.reshape(n_demos, -1)
        self.mean_w = flat.mean(axis=0)
        centred = flat - self.mean_w
        self.cov_w = centred.T @ centred / max(n_demos - 1, 1)
        residual = (x - fitted).reshape(-1, self.n_dims)
        self.obs_cov = residual.T @ residual / residual.shape[0]
        return self

    @classmethod
    def from_weights(
        cls,
        n_basis: int,
        width: float,
        mean_w: np.ndarray,
        cov_w: np.ndarray,
        n_dims: int = 3,
        reg: float = 1e-9,
        obs_cov: np.ndarray | None = None,
    ) -> 'ProMP':
        """Return a ProMP with a given weight distribution ``mean_w (D,)``, ``cov_w (D, D)``.

        Here D = n_dims * n_basis.
        """
        promp = cls(n_basis, width, n_dims, reg)
        size = promp.n_dims * promp.n_basis
        mean_w = _finite('mean_w', np.array(mean_w, dtype=float))
        cov_w = _finite('cov_w', np.array(cov_w, dtype=float))
        if mean_w.shape != (size,) or cov_w.shape != (size, size):
            raise ShapeError(
                f'mean_w ({size},) and cov_w ({size}, {size}) expected, got {mean_w.shape} '
                f'and {cov_w.shape}'
            )
        promp.mean_w, promp.cov_w = mean_w, cov_w
        if obs_cov is not None:
            promp.obs_cov = np.array(obs_cov, dtype=float).reshape(promp.n_dims, promp.n_dims)
        return promp

    def copy_with(self, mean_w: np.ndarray, cov_w: np.ndarray) -> 'ProMP':
        # Skips __init__'s checks: the basis parameters were checked when ``self`` was made.
        promp = object.__new__(ProMP)
        promp.__dict__.update(self.__dict__)
        promp.mean_w, promp.cov_w = mean_w, cov_w
        return promp

    # -- conditioning -----------------------------------------------------------------------------
    def observation_matrix(self, phases: np.ndarray) -> np.ndarray:
        """Stacked Psi_t^T of Eq. (1) for ``phases (m,)``, shape (m * n_dims, n_dims * n_basis).

        Rows are ordered via-point-major: (point 0, x), (point 0, y), ..., (point 1, x), ...
        """
        return self._block(phases).reshape(-1, self.n_dims * self.n_basis)

    def _add_observation_cov(
        self, innovation: np.ndarray, cov: float | np.ndarray, m: int
    ) -> None:
        """Add Sigma_x* to ``innovation (m n, m n)`` in place.

        Raises on a covariance of the wrong shape.
        """
        cov = _finite('cov', np.asarray(cov, dtype=float))
        n = self.n_dims
        if cov.ndim == 0 or cov.shape == (m,):
            if not cov.min() > 0:
                raise IPrompError(f'desired variance must be positive, got {cov}')
            # A variance per via-point lands on the diagonal: a strided view of the flat matrix.
            innovation.reshape(-1)[::m * n + 1] += cov if cov.ndim == 0 else cov.repeat(n)
            return
        if cov.shape == (n, n):
            cov = np.broadcast_to(cov, (m, n, n))
        elif cov.shape != (m, n, n):
            raise ShapeError(
                f'cov must be a scalar, ({m},), ({n}, {n}) or ({m}, {n}, {n}), got {cov.shape}'
            )
        index = np.arange(m)
        innovation.reshape(m, n, m, n)[index, :, index, :] += cov

    def condition(
        self, phases: np.ndarray, positions: np.ndarray, cov: float | np.ndarray
    ) -> 'ProMP':
        """Condition on via-points, all in one update (Eqs. (6)-(7)); returns a new ProMP.

        ``mu_w* = mu_w + Sigma_w H^T (Sigma_x* + H Sigma_w H^T)^-1 (X* - H mu_w)`` and
        ``Sigma_w* = Sigma_w - Sigma_w H^T (Sigma_x* + H Sigma_w H^T)^-1 H Sigma_w`` with H the
        stacked Psi_t^T of all via-points. This equals conditioning on them one after another.

        Parameters
        ----------
        phases : array, shape (m,)
            Phase of each via-point.
        positions : array, shape (m, n_dims)
            X*, the desired positions.
        cov : float or array, shape (m,), (n_dims, n_dims) or (m, n_dims, n_dims)
            Sigma_x*, the desired observation covariance: one variance for all, one variance per
            via-point, one matrix for all, or one matrix per via-point.
        """
        return self.prepare_condition(phases, cov).apply(self, positions)

    def prepare_condition(self, phases: np.ndarray, cov: float | np.ndarray) -> 'Conditioning':
        """Return the part of Eqs. (6)-(7) that does not depend on the via-points' positions.

        The gain and Sigma_w* depend only on Sigma_w, the phases and Sigma_x*: a planner whose
        prior covariance is the same for every plan prepares them once and applies them to each
        plan's mean.
        """
        z = _phases('phases', phases)
        m = len(z)
        h = self.observation_matrix(z)
        sigma_h = self.cov_w @ h.T                                   # (D, m n)
        innovation = h @ sigma_h
        self._add_observation_cov(innovation, cov, m)
        # LAPACK's Cholesky solve: one call that also tells whether the innovation is positive
        # definite.
        _, gain_t, info = dposv(innovation, sigma_h.T, overwrite_a=True)   # K^T, (m n, D)
        if info != 0:
            raise IPrompError(
                'conditioning covariance is not positive definite: give positive desired '
                'variances (or positive definite desired covariances)'
            )
        cov_w = self.cov_w - sigma_h @ gain_t
        return Conditioning(
            prior_cov=self.cov_w,
            observation=h,
            gain=gain_t.T,
            cov_w=0.5 * (cov_w + cov_w.T),
            n_points=m,
        )

    # -- evaluation -------------------------------------------------------------------------------
    def mean(self, phases: np.ndarray) -> np.ndarray:
        """Mean trajectory Psi_t^T mu_w at ``phases (n,)``, shape (n, n_dims)."""
        return self.basis(phases) @ self._weights(self.mean_w).T

    def cov(self, phases: np.ndarray) -> np.ndarray:
        """Marginal covariance Psi_t^T Sigma_w Psi_t + Sigma_x (Eq. (4)) at ``phases (n,)``.

        Its shape is (n, n_dims, n_dims).
        """
        z = _phases('phases', phases)
        k, n = self.n_basis, self.n_dims
        # sum_kl psi_k psi_l Sigma_w[(d, k), (e, l)]: the basis' outer products (cached) times
        # Sigma_w laid out as (k l, d e), one product for every sample at once.
        outer = _basis_outer(k, self.width, z.tobytes())                           # (m, k k)
        blocks = self.cov_w.reshape(n, k, n, k).transpose(1, 3, 0, 2).reshape(k * k, n * n)
        return (outer @ blocks).reshape(len(z), n, n) + self.obs_cov

    def sample(
        self, phases: np.ndarray, n_samples: int, rng: np.random.Generator | int | None = None
    ) -> np.ndarray:
        """Trajectories of weights drawn from N(mu_w, Sigma_w), shape (n_samples, n, n_dims).

        Sigma_x is not added: samples are the smooth paths the weights describe.
        """
        rng = np.random.default_rng(rng)
        weights = rng.multivariate_normal(
            self.mean_w, self.cov_w, size=int(n_samples), method='eigh'
        )
        return self.basis(phases) @ self._weights(weights).transpose(0, 2, 1)
