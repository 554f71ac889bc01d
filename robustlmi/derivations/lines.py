"""The proof lines of Theorems 1 and 2, transcribed from the paper.

Each line is typed from the paper, not derived from another line, so that the checks of
:mod:`robustlmi.derivations.theorem1` and :mod:`robustlmi.derivations.theorem2` compare
independent transcriptions.
"""

from __future__ import annotations

from typing import Any

from .problem import SymbolicProblem

__all__ = ["theorem1_lines", "theorem2_lines"]


def theorem1_lines(pb: SymbolicProblem) -> dict[str, Any]:
    r"""The matrices inside ``x^T [ . ] x`` on each line of the proof of Theorem 1.

    Parameters
    ----------
    pb : SymbolicProblem

    Returns
    -------
    dict
        ``line3 .. line6`` (display eq:the1:Vdot1, typos corrected), ``line4_printed``
        (with the paper's second :math:`\alpha P_i`), ``lyapunov_residual``, the three
        bounds ``prev_K*``, ``next_K*``, ``alpha*`` of Eqs. (40)-(42), ``final`` (the
        bound after Eq. (42)) and the LMI pieces ``M``, ``H``, ``U`` of Eqs. (22)-(24).

    Notes
    -----
    With :math:`K_{i+1}` the new gain, line 3 is

    .. math:: P(A - BK_{i+1}) + (A - BK_{i+1})^T P + \alpha P.

    References
    ----------
    Ngo & Godtliebsen, proof of Theorem 1 and Eqs. (22)-(24).

    Raises
    ------
    ShapeError
        If the matrices of ``pb`` do not fit together (sympy's).

    Examples
    --------
    >>> from robustlmi.derivations import symbolic_problem
    >>> sorted(theorem1_lines(symbolic_problem(2, 1)))[:3]
    ['H', 'M', 'U']
    """
    A, B, K0, K1 = pb.A, pb.B, pb.K_i, pb.K_next
    P, Ph, dP, Q, R, I = pb.P, pb.P_hat, pb.dP, pb.Q, pb.R, pb.I
    a, b, g1, g2 = pb.alpha, pb.beta, pb.gamma1, pb.gamma2
    Acl0, Acl1 = A - B * K0, A - B * K1
    L: dict[str, Any] = {}
    # eq:the1:Vdot1, line 3
    L["line3"] = P * Acl1 + Acl1.T * P + a * P
    # line 4: the K_i split (one alpha P; the paper's second bracket repeats it)
    L["line4"] = (P * Acl0 + Acl0.T * P + a * P) + (P * B * (K0 - K1) + (K0 - K1).T * B.T * P)
    L["line4_printed"] = (P * Acl0 + Acl0.T * P + a * P) + (
        P * B * (K0 - K1) + (K0 - K1).T * B.T * P + a * P
    )
    # line 5: Lyapunov identity for K_i eliminates A, and P = P_hat + dP
    L["line5"] = -(Q + K0.T * R * K0) + (
        (Ph + dP) * B * (K0 - K1) + (K0 - K1).T * B.T * (Ph + dP) + a * Ph + a * dP
    )
    # line 6: expanded
    L["line6"] = (
        -Q
        - K0.T * R * K0
        + Ph * B * K0
        + K0.T * B.T * Ph
        + a * Ph
        + dP * B * K0
        + K0.T * B.T * dP
        - dP * B * K1
        - K1.T * B.T * dP
        - Ph * B * K1
        - K1.T * B.T * Ph
        + a * dP
    )
    # Eq. (32) with the cost of erratum E3: zero for the true kernel P of K_i
    L["lyapunov_residual"] = P * Acl0 + Acl0.T * P + Q + K0.T * R * K0
    # Eq. (40)
    L["prev_K"] = dP * B * K0 + K0.T * B.T * dP
    L["prev_K_mid"] = dP * dP.T / g1 + g1 * (B * K0).T * (B * K0)
    L["prev_K_upper"] = b**2 / g1 * I + g1 * K0.T * B.T * B * K0
    # Eq. (41)
    L["next_K"] = -dP * B * K1 - K1.T * B.T * dP
    L["next_K_mid"] = g2 * dP * dP.T + (B * K1).T * (B * K1) / g2
    L["next_K_upper"] = b**2 * g2 * I + K1.T * B.T * B * K1 / g2
    # Eq. (42)
    L["alpha"] = a * dP
    L["alpha_mid"] = a * (dP * dP.T / 2 + I)
    L["alpha_upper"] = (a * b**2 / 2 + a) * I
    # bound display after Eq. (42) (= the final condition, P_i read as P_hat)
    L["final"] = (
        -Q
        - K0.T * R * K0
        + Ph * B * K0
        + K0.T * B.T * Ph
        + a * (Ph + b**2 / 2 * I + I)
        + b**2 * g2 * I
        + b**2 / g1 * I
        - Ph * B * K1
        - K1.T * B.T * Ph
        + g1 * K0.T * B.T * B * K0
        + K1.T * B.T * B * K1 / g2
    )
    # Eqs. (23), (24), (22)
    L["M"] = (
        -Q
        - K0.T * R * K0
        + Ph * B * K0
        + K0.T * B.T * Ph
        + g1 * K0.T * B.T * B * K0
        + b**2 * g2 * I
    )
    L["H"] = Ph + b**2 / 2 * I + I
    L["U"] = L["M"] - Ph * B * K1 - K1.T * B.T * Ph + a * L["H"]
    return L


def theorem2_lines(pb: SymbolicProblem, C: Any, H: Any) -> dict[str, Any]:
    r"""The bound matrices of the proof of Theorem 2 (frequent policy update).

    Parameters
    ----------
    pb : SymbolicProblem
    C : matrix
        :math:`\Delta P_{i,\max} = \mathrm{maximize}(\Delta P_i, x)` (symmetric).
    H : matrix
        :math:`H_i = \mathrm{maximize}(\Delta P_i B K_i + K_i^T B^T \Delta P_i, x)`.

    Returns
    -------
    dict
        ``Hi_lower`` (Eq. 45), ``next_K*`` (Eq. 46), ``alpha*`` (Eq. 47), ``final``
        (Eq. 48 with :math:`H_i` and :math:`\alpha I` restored), and the LMI pieces
        ``M``, ``V`` of Eqs. (29)-(30) with :math:`\Delta P_{\max}^T\Delta P_{\max}`
        read as :math:`C C^T` (equal for symmetric ``C``).

    References
    ----------
    Ngo & Godtliebsen, proof of Theorem 2 and Eqs. (29)-(30).

    Raises
    ------
    ShapeError
        If the matrices do not fit together (sympy's).

    Examples
    --------
    >>> from robustlmi.derivations import symbolic_matrix, symbolic_problem
    >>> C = symbolic_matrix("c", 2, 2, symmetric=True)
    >>> H = symbolic_matrix("h", 2, 2, symmetric=True)
    >>> "V" in theorem2_lines(symbolic_problem(2, 1), C, H)
    True
    """
    B, K0, K1 = pb.B, pb.K_i, pb.K_next
    Ph, dP, Q, R, I = pb.P_hat, pb.dP, pb.Q, pb.R, pb.I
    a, g2 = pb.alpha, pb.gamma2
    L: dict[str, Any] = {}
    L["Hi_lower"] = dP * B * K0 + K0.T * B.T * dP
    L["next_K"] = -dP * B * K1 - K1.T * B.T * dP
    L["next_K_mid"] = g2 * dP * dP.T + (B * K1).T * (B * K1) / g2
    L["next_K_upper"] = g2 * C * C.T + K1.T * B.T * B * K1 / g2
    L["alpha"] = a * dP
    L["alpha_mid"] = a * (dP * dP.T / 2 + I)
    L["alpha_upper"] = a * (C * C.T / 2 + I)
    L["final"] = (
        -Q
        - K0.T * R * K0
        + Ph * B * K0
        + K0.T * B.T * Ph
        + H
        + a * (Ph + C * C.T / 2 + I)
        - Ph * B * K1
        - K1.T * B.T * Ph
        + g2 * C * C.T
        + K1.T * B.T * B * K1 / g2
    )
    L["M"] = -Q - K0.T * R * K0 + Ph * B * K0 + K0.T * B.T * Ph + H
    L["V"] = L["M"] + g2 * C * C.T - Ph * B * K1 - K1.T * B.T * Ph + a * (Ph + C * C.T / 2 + I)
    return L
