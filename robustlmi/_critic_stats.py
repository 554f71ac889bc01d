"""Estimators and coefficient covariances of the critic's regression (private).

The public entry points are :func:`robustlmi.critic.fit_value_function` and
:func:`robustlmi.critic.regress_value_kernel`; this module holds their numerical parts:

* :func:`lagged_instruments`: the rows of chained IRL data that have a predecessor, and the
  instrument of each (the quadratic basis of the measurement one interval earlier);
* :func:`solve_equilibrated`: least squares, or instrumental variables, by QR on
  column-equilibrated matrices;
* :func:`coefficient_covariance`: the paper's covariance, cluster-robust, Newey-West, the
  delete-one-block jackknife and the moving-block bootstrap;
* :func:`rounding_floor`: the componentwise first-order bound of rounding errors in the data;
* :func:`block_labels`: episodes split into contiguous blocks for the jackknife and the
  bootstrap.

Errata E20 (errors in variables and dependent intervals) and E21 (the rounding floor) give the
reasons and the derivations.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import linalg

from .exceptions import InsufficientDataError, InsufficientExcitationError, InvalidInputError

__all__ = [
    "lagged_instruments",
    "solve_equilibrated",
    "coefficient_covariance",
    "rounding_floor",
    "block_labels",
    "default_block_length",
    "jackknife_feasible",
    "ROUNDING_PRECISION",
]

#: Default relative precision of the data behind :func:`rounding_floor`: 64 units of
#: roundoff, a margin over the few tens of units that simulated cost integrals carry (errata
#: E21). The safety study measures the coverage of noise-free data with it (its case 1).
ROUNDING_PRECISION = 64.0 * np.finfo(float).eps


def lagged_instruments(x_start: np.ndarray, episodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows with a chained predecessor and, for each, the state one interval before its start.

    Parameters
    ----------
    x_start : ndarray, shape (N, n)
        Measured start states, in the order collected.
    episodes : ndarray, shape (N,)
        Episode labels; rows ``k - 1`` and ``k`` are chained when their labels agree.

    Returns
    -------
    rows : ndarray of int
        Indices ``k`` whose predecessor ``k - 1`` is in the same episode.
    lagged : ndarray, shape (len(rows), n)
        ``x_start[k - 1]`` for each of them: measured before row ``k`` starts, so independent
        of the measurement noise at both ends of row ``k`` and of the process noise within it.
    """
    same = np.r_[False, episodes[1:] == episodes[:-1]]
    rows = np.nonzero(same)[0]
    return rows, x_start[rows - 1]


def default_block_length(n_rows: int) -> int:
    """``max(3, ceil(N^(1/3)))``: the block length of the jackknife and the bootstrap."""
    return max(3, math.ceil(n_rows ** (1.0 / 3.0)))


def block_labels(episodes: np.ndarray, block_length: int | None) -> np.ndarray:
    """Split each episode into contiguous blocks of at least ``block_length`` rows.

    ``None`` chooses ``max(3, ceil(N^(1/3)))``: the scores of the instrumental-variable fit are
    uncorrelated beyond lag 2 (errata E20), so blocks of three or more rows leave only the
    correlation across block boundaries out, and the number of blocks grows with ``N``. An
    episode of ``L`` rows becomes ``max(1, L // block_length)`` blocks of nearly equal length
    (so no block is shorter than ``block_length`` unless its episode is). Blocks never cross
    episodes.
    """
    N = episodes.shape[0]
    block_length = default_block_length(N) if block_length is None else block_length
    index = np.unique(episodes, return_inverse=True)[1].ravel()
    order = np.argsort(index, kind="stable")  # rows of each episode together, in row order
    starts = np.r_[0, np.nonzero(np.diff(index[order]))[0] + 1]
    sizes = np.diff(np.r_[starts, N])
    position = np.empty(N, dtype=np.int64)
    position[order] = np.arange(N) - np.repeat(starts, sizes)  # row's place in its episode
    size = sizes[index]
    n_blocks = np.maximum(1, size // int(block_length))
    keys = index.astype(np.int64) * (N + 1) + (position * n_blocks) // size
    return np.unique(keys, return_inverse=True)[1].ravel()


def solve_equilibrated(Xs: np.ndarray, Y: np.ndarray, Zs: np.ndarray | None):
    """Least squares (``Zs is None``) or just-identified instrumental variables, by QR.

    Returns ``(w, H, r_factor, M)``: the coefficients ``w = M Y`` of the equilibrated problem,
    the rows ``H`` whose Gram matrix is ``R^T R`` (``Xs`` itself for least squares, the
    projection of ``Xs`` on the instruments' column space for IV), the triangular factor
    ``R`` and the solution operator ``M`` (``X^+``, or ``(Z^T X)^{-1} Z^T``).

    Raises
    ------
    InsufficientExcitationError
        If there are no more rows than coefficients, or the instruments do not determine the
        coefficients (``Q_Z^T X`` singular).
    """
    if Xs.shape[0] <= Xs.shape[1]:
        raise InsufficientExcitationError(
            f"insufficient data: {Xs.shape[0]} rows for {Xs.shape[1]} coefficients",
            rank=Xs.shape[0], required_rank=Xs.shape[1], weak_directions=[])
    if Zs is None:
        q_factor, r_factor = linalg.qr(Xs, mode="economic")
        M = linalg.solve_triangular(r_factor, q_factor.T)
        return M @ Y, Xs, r_factor, M
    qz = linalg.qr(Zs, mode="economic")[0]
    projected = qz.T @ Xs  # square: as many instruments as coefficients
    qb, r_factor = linalg.qr(projected)
    diagonal = np.abs(np.diag(r_factor))
    if diagonal.min() <= Xs.shape[0] * np.finfo(float).eps * diagonal.max():
        raise InsufficientExcitationError(
            "insufficient excitation: the lagged states do not determine the value kernel "
            "(weak instruments); collect longer chained episodes or more varied initial states",
            rank=int(np.sum(diagonal > Xs.shape[0] * np.finfo(float).eps * diagonal.max())),
            required_rank=Xs.shape[1], weak_directions=[])
    M = linalg.solve_triangular(r_factor, (qz @ qb).T)
    return M @ Y, qz @ projected, r_factor, M


def _moving_blocks(episodes: np.ndarray, block_length: int | None) -> list[np.ndarray]:
    """Every run of ``block_length`` consecutive rows within one episode (Künsch's moving
    blocks); an episode shorter than that is one block."""
    length = default_block_length(episodes.size) if block_length is None else block_length
    order = np.argsort(episodes, kind="stable")  # rows of each episode together, in row order
    edges = np.r_[0, np.nonzero(np.diff(episodes[order]))[0] + 1, episodes.size]
    blocks = []
    for first, last in zip(edges[:-1], edges[1:], strict=True):
        rows = order[first:last]
        if rows.size <= length:
            blocks.append(rows)
        else:
            blocks += [rows[start:start + length] for start in range(rows.size - length + 1)]
    return blocks


def jackknife_feasible(groups: np.ndarray, n_coefficients: int) -> bool:
    """Whether there are at least 2 groups and every fit without one group keeps more rows
    than coefficients."""
    counts = np.unique(groups, return_counts=True)[1]
    return counts.size >= 2 and groups.size - counts.max() > n_coefficients


def _refit(Xs, Y, Zs, keep):
    return solve_equilibrated(Xs[keep], Y[keep], None if Zs is None else Zs[keep])[0]


def _leave_one_group_out(Xs, Y, M, w, index, G) -> np.ndarray:
    """The fits without each group, by the leave-group-out identity (no refit).

    With ``w = M Y``, ``M = (Z^T X)^{-1} Z^T`` (``Z = X`` for least squares), removing the rows
    ``g`` gives ``w_(g) = w - M_g (I - X_g M_g)^{-1} e_g``, where ``M_g`` are the columns of
    ``M`` of those rows and ``e_g = Y_g - X_g w`` their residuals (Woodbury's identity on
    ``Z^T X - Z_g^T X_g``). One small solve per group instead of one fit per group.

    Raises
    ------
    numpy.linalg.LinAlgError
        If removing a group leaves the coefficients undetermined.
    """
    residuals = Y - Xs @ w
    counts = np.bincount(index, minlength=G)
    if np.all(counts == 1):  # single rows: vectorised
        leverage = np.einsum("ij,ji->i", Xs, M)
        if np.any(np.abs(1.0 - leverage) <= 1e-12):
            raise np.linalg.LinAlgError("a row carries the whole fit")
        order = np.argsort(index)
        shift = M[:, order] * (residuals[order] / (1.0 - leverage[order]))
        return w[None, :] - shift.T
    replicates = np.empty((G, w.size))
    for g in range(G):
        rows = np.nonzero(index == g)[0]
        M_g = M[:, rows]
        inner = np.eye(rows.size) - Xs[rows] @ M_g
        replicates[g] = w - M_g @ np.linalg.solve(inner, residuals[rows])
    return replicates


def coefficient_covariance(kind: str, *, Xs, Y, Zs, H, r_factor, residuals, dof: int,
                           M=None, w=None, groups=None, hac_lags: int | None = None,
                           n_bootstrap: int = 999, block_length: int | None = None,
                           rng=None) -> np.ndarray:
    """Covariance of the equilibrated coefficients ``w`` (see ``fit_value_function``, Notes).

    ``kind`` is ``"ols"`` (``sigma2 (H^T H)^{-1}``), ``"cluster"``, ``"hac"`` (sandwiches with
    the scores ``h_t e_t``), ``"jackknife"`` (the fits without each of the ``groups``, from
    the solution operator ``M`` and the coefficients ``w``) or
    ``"bootstrap"`` (the moving-block bootstrap: draw runs of ``block_length`` consecutive rows
    of one episode, ``groups`` being the episodes, with replacement, and refit).

    Raises
    ------
    InvalidInputError
        For the cluster or jackknife covariance with fewer than 2 groups.
    InsufficientDataError
        If a jackknife refit, or more than a tenth of the bootstrap refits, is rank deficient.
    """
    N, p = H.shape
    if kind in ("ols", "hac", "cluster"):  # the refitting covariances need no bread
        r_inverse = linalg.solve_triangular(r_factor, np.eye(p))
        bread = r_inverse @ r_inverse.T
    if kind == "ols":
        return bread * float(residuals @ residuals / dof)
    if kind == "hac":
        scores = H * residuals[:, None]
        lags = int(np.floor(4.0 * (N / 100.0) ** (2.0 / 9.0))) if hac_lags is None else hac_lags
        meat = scores.T @ scores
        for lag in range(1, min(lags, N - 1) + 1):
            gamma = scores[lag:].T @ scores[:-lag]
            meat += (1.0 - lag / (lags + 1.0)) * (gamma + gamma.T)
        return bread @ (meat * (N / (N - p))) @ bread
    index = np.unique(groups, return_inverse=True)[1].ravel()
    G = int(index.max()) + 1
    if G < 2 and kind != "bootstrap":  # moving blocks need no second episode
        raise InvalidInputError(
            f"covariance={kind!r} needs at least 2 episodes or blocks; with one short "
            "trajectory use covariance='hac'")
    if kind == "cluster":
        sums = np.zeros((G, p))
        np.add.at(sums, index, H * residuals[:, None])
        meat = sums.T @ sums * (G / (G - 1)) * ((N - 1) / (N - p))
        return bread @ meat @ bread
    try:
        if kind == "jackknife":
            replicates = _leave_one_group_out(Xs, Y, M, w, index, G)
            centred = replicates - replicates.mean(axis=0)
            return centred.T @ centred * ((G - 1) / G)
        rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        blocks = _moving_blocks(index, block_length)
        draws = math.ceil(N / np.mean([len(block) for block in blocks]))
        replicates = []
        for _ in range(int(n_bootstrap)):
            rows = np.concatenate([blocks[j] for j in rng.integers(0, len(blocks), draws)])
            try:
                replicates.append(_refit(Xs, Y, Zs, rows))
            except (InsufficientExcitationError, linalg.LinAlgError):
                continue  # a draw without enough distinct blocks; it is counted below
        if len(replicates) < 0.9 * int(n_bootstrap):
            raise InsufficientExcitationError(
                f"{int(n_bootstrap) - len(replicates)} of {int(n_bootstrap)} resamples are "
                "rank deficient", rank=0, required_rank=p, weak_directions=[])
        return np.cov(np.array(replicates), rowvar=False)
    except (InsufficientExcitationError, linalg.LinAlgError) as exc:
        raise InsufficientDataError(
            f"covariance={kind!r}: a fit without some of the {G} blocks is rank deficient, so "
            "the spread of the estimate cannot be measured; collect more episodes") from exc


def rounding_floor(Xs: np.ndarray, Y: np.ndarray, M: np.ndarray, w: np.ndarray,
                   precision: float) -> np.ndarray:
    """Componentwise bound on the change of ``w = M Y`` when every entry of ``X`` and ``Y``
    moves by ``precision`` of its magnitude (first order; errata E21).

    For ``M = (Z^T X)^{-1} Z^T`` (``X^+`` for least squares) and perturbations
    ``|dX| <= rho |X|``, ``|dY| <= rho |Y|``, ``|dw| <= rho |M| (|Y| + |X| |w|)`` to first
    order.
    """
    return precision * (np.abs(M) @ (np.abs(Y) + np.abs(Xs) @ np.abs(w)))
