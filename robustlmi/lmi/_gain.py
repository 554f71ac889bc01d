"""The gain side of a policy update (private): constraints, sector vertices, the gain bound.

* :class:`GainConstraints`: linear constraints ``lower <= K <= upper``, ``A vec(K) <= b``;
* :func:`saturation_vertices`: the vertices ``θ`` of the sector box of input saturation;
* :class:`_GainBoundLMI`: sizes, the gain-bound LMI ``[[zeta I, K^T], [K, I]] ⪰ 0``
  (Eq. (22), errata E6) and the linear constraints on ``z``, shared by
  :class:`~robustlmi.lmi.PolicyLMI` and :class:`~robustlmi.lmi.VertexLMI`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["GainConstraints", "saturation_vertices"]


@dataclass(frozen=True)
class GainConstraints:
    """Linear constraints on the new gain: ``lower <= K <= upper`` and ``A vec(K) <= b``.

    Parameters
    ----------
    lower, upper : ndarray, shape (m, n), optional
        Elementwise bounds (``-inf``/``inf`` where free). In the glucose example physiology
        fixes the signs: ``K[0, 0] <= 0`` (insulin rises with glucose) and ``K[0, 1] >= 0``.
    A, b : ndarray, optional
        General inequalities on ``vec(K)`` (row-major), ``A`` of shape ``(p, m n)``.

    Notes
    -----
    These encode domain knowledge about admissible gains. They shrink the feasible set, so
    they can only lower the optimal decay rate; they do not weaken the certificate.
    """

    lower: np.ndarray | None = None
    upper: np.ndarray | None = None
    A: np.ndarray | None = None
    b: np.ndarray | None = None

    def rows(self, m: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        """All constraints as ``G vec(K) <= h`` (infinite bounds dropped)."""
        size = m * n
        G_rows, h = [np.zeros((0, size))], [np.zeros(0)]
        if self.upper is not None:
            upper = np.broadcast_to(np.asarray(self.upper, float), (m, n)).ravel()
            finite = np.isfinite(upper)
            G_rows.append(np.eye(size)[finite])
            h.append(upper[finite])
        if self.lower is not None:
            lower = np.broadcast_to(np.asarray(self.lower, float), (m, n)).ravel()
            finite = np.isfinite(lower)
            G_rows.append(-np.eye(size)[finite])
            h.append(-lower[finite])
        if self.A is not None:
            G_rows.append(np.asarray(self.A, float).reshape(-1, size))
            h.append(np.asarray(self.b, float).ravel())
        return np.vstack(G_rows), np.concatenate(h)

    def violation(self, K) -> float:
        """Largest violation ``max(G vec(K) - h)`` (``<= 0`` when satisfied)."""
        K = np.asarray(K, float)
        G, h = self.rows(*K.shape)
        return float(np.max(G @ K.ravel() - h)) if h.size else -np.inf


def saturation_vertices(saturating) -> tuple[np.ndarray, ...]:
    """The vertices ``θ`` of the sector box: nominal ``θ = 1`` first, then every subset of the
    saturating channels set to 0.

    Parameters
    ----------
    saturating : array_like of bool, shape (m,)
        Which inputs can saturate.

    Returns
    -------
    tuple of ndarray
        ``2^k`` vectors of 0/1 for ``k`` saturating channels.

    Raises
    ------
    ValueError
        If ``saturating`` cannot be read as booleans.

    Examples
    --------
    >>> [v.tolist() for v in saturation_vertices([True, False])]
    [[1.0, 1.0], [0.0, 1.0]]
    """
    saturating = np.asarray(saturating, dtype=bool)
    channels = np.flatnonzero(saturating)
    vertices = []
    for mask in range(2 ** channels.size):
        theta = np.ones(saturating.size)
        for bit, channel in enumerate(channels):
            if mask >> bit & 1:
                theta[channel] = 0.0
        vertices.append(theta)
    return tuple(vertices)


class _GainBoundLMI:
    """Sizes, the gain-bound LMI and the linear gain constraints, shared by both LMI classes.

    Subclasses provide ``B``, ``gain_bound``, ``constraints`` and ``n_variables``; ``K``
    occupies the first ``m n`` entries of ``z`` (row-major).
    """

    @property
    def n(self) -> int:
        """Number of states."""
        return self.B.shape[0]

    @property
    def m(self) -> int:
        """Number of inputs."""
        return self.B.shape[1]

    @property
    def zeta(self) -> float:
        """``zeta = gain_bound**2`` of the gain-bound LMI."""
        return float(self.gain_bound) ** 2

    def gain_matrix(self, K) -> np.ndarray:
        """Assemble ``G = [[zeta I, K^T], [K, I]]`` (``G ⪰ 0`` iff ``||K||_2^2 <= zeta``)."""
        n, m = self.n, self.m
        K = np.asarray(K, dtype=float).reshape(m, n)
        G = np.zeros((n + m, n + m))
        G[:n, :n] = self.zeta * np.eye(n)
        G[n:, n:] = np.eye(m)
        G[n:, :n] = K
        G[:n, n:] = K.T
        return G

    def linear_constraints(self) -> tuple[np.ndarray, np.ndarray]:
        """The gain constraints as ``G_lin z <= h`` on the whole decision vector."""
        if self.constraints is None:
            return np.zeros((0, self.n_variables)), np.zeros(0)
        G, h = self.constraints.rows(self.m, self.n)
        padded = np.zeros((G.shape[0], self.n_variables))
        padded[:, : self.m * self.n] = G
        return padded, h


