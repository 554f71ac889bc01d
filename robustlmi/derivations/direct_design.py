r"""Checks of the direct data-driven design (erratum E23; ``robustlmi.direct``).

* ``direct_data_equation``: integrating ``xdot = A x + B u`` over an interval gives
  ``x(t+T) - x(t) - B ∫u = A ∫x`` (plus the integral of the equation's residual, zero along
  solutions);
* ``direct_box_spectral_bound``: ``|Δ_ij| <= D_ij`` implies ``y^T Δ x <= |y|^T D |x|``, so
  ``||Δ||_2 <= ||D||_2`` for a non-symmetric box;
* ``direct_petersen_step``: ``ΔX + XΔ^T ⪯ μρ²I + XX/μ`` for ``ΔΔ^T ⪯ ρ²I`` and ``μ > 0``,
  the robust LMI over the ball, and its Schur complement;
* ``direct_change_of_variables``: ``(A - BK)X + X(A - BK)^T = AX - BY + (AX - BY)^T`` for
  ``Y = KX``, and the congruence by ``P = X^{-1}`` that makes the rate robust RL's ``alpha``.
"""

from __future__ import annotations

import itertools
from typing import Any

import sympy as sp

from .framework import (
    KIND_CERTIFICATE,
    KIND_IDENTITY,
    KIND_TERMWISE,
    Statement,
    Verdict,
    _combine,
    _register,
)
from .problem import symbolic_matrix
from .verify import (
    verify_equality,
    verify_nonnegative,
    verify_psd_certificate,
    verify_schur_complement,
)

__all__: list[str] = []

_TAU, _T0, _T = sp.symbols("tau t T", real=True)


def _integral(expr: Any) -> Any:
    """``∫_t^{t+T} expr dτ`` entrywise by the two rules the check rests on: linearity (constant
    factors out, sums split) and the fundamental theorem for derivatives,
    ``∫ f'(τ) dτ = f(t+T) - f(t)``."""

    def one(entry):
        total = sp.Integer(0)
        for term in sp.Add.make_args(sp.expand(entry)):
            factor, function = term.as_independent(_TAU, as_Add=False)
            if isinstance(function, sp.Derivative):
                inner = function.expr
                total += factor * (inner.subs(_TAU, _T0 + _T) - inner.subs(_TAU, _T0))
            else:
                total += factor * sp.Integral(function, (_TAU, _T0, _T0 + _T))
        return total

    return expr.applyfunc(one)


def _st_data_equation() -> tuple[Statement, ...]:
    return (
        Statement(r"x(t+T) - x(t) - B \int_t^{t+T} u\,d\tau", "=",
                  r"A \int_t^{t+T} x\,d\tau + \int_t^{t+T} (\dot x - A x - B u)\,d\tau",
                  r"the last integral vanishes along solutions of $\dot x = A x + B u$"),
    )


@_register(
    "direct_data_equation",
    "Erratum E23 (identification): the data equation of robustlmi.identification",
    KIND_IDENTITY,
    "x(t+T) - x(t) - B ∫u dτ = A ∫x dτ + ∫(xdot - A x - B u) dτ for arbitrary functions x(τ), "
    "u(τ) (fundamental theorem of calculus and linearity of the integral), n=2, m=1 and "
    "n=3, m=2; the residual integral is zero along solutions of xdot = A x + B u.",
    _st_data_equation,
)
def _v_data_equation() -> Verdict:
    parts = []
    for n, m in ((2, 1), (3, 2)):
        x = sp.Matrix([sp.Function(f"x{i + 1}")(_TAU) for i in range(n)])
        u = sp.Matrix([sp.Function(f"u{j + 1}")(_TAU) for j in range(m)])
        A = symbolic_matrix("a", n, n)
        B = symbolic_matrix("b", n, m)
        lhs = x.subs(_TAU, _T0 + _T) - x.subs(_TAU, _T0) - B * _integral(u)
        rhs = A * _integral(x) + _integral(x.diff(_TAU) - A * x - B * u)
        parts.append((f"n={n}, m={m}", verify_equality(lhs, rhs)))
    return _combine(parts)


def _st_box_bound() -> tuple[Statement, ...]:
    return (
        Statement(r"|y|^T D |x| - y^T \Delta x", "=",
                  r"\sum_{ij} 2 w_{ij} D_{ij} |y_i| |x_j|",
                  r"$\Delta_{ij} = \sigma_{ij}(1 - 2 w_{ij}) D_{ij}$, "
                  r"$\sigma_{ij} = \mathrm{sign}(y_i x_j)$, $w_{ij} \in [0, 1]$"),
        Statement(r"\|\Delta\|_2 = \max_{\|x\| = \|y\| = 1} y^T \Delta x", "≤", r"\|D\|_2",
                  r"since $\||x|\| = \|x\|$; attained at $\Delta = D$"),
    )


@_register(
    "direct_box_spectral_bound",
    "Erratum E23 (the set): robustlmi.identification.box_spectral_bound, the non-symmetric "
    "form of erratum E7",
    KIND_TERMWISE,
    "For |Δ_ij| <= D_ij, written Δ_ij = σ_ij (1 - 2 w_ij) D_ij with σ_ij the sign of y_i x_j "
    "and w_ij in [0, 1], |y|^T D |x| - y^T Δ x = Σ 2 w_ij D_ij |y_i||x_j| >= 0 termwise, for "
    "every sign pattern of x and y (n = 2 and a 2x3 box); hence ||Δ||_2 <= ||D||_2.",
    _st_box_bound,
)
def _v_box_bound() -> Verdict:
    parts = []
    for rows, cols in ((2, 2), (2, 3)):
        a = sp.symbols(f"a1:{rows + 1}", nonnegative=True)  # |y_i|
        b = sp.symbols(f"b1:{cols + 1}", nonnegative=True)  # |x_j|
        D = symbolic_matrix("d", rows, cols, nonnegative=True)
        w = symbolic_matrix("w", rows, cols, nonnegative=True)
        for s in itertools.product((1, -1), repeat=rows + cols):
            y = [s[i] * a[i] for i in range(rows)]
            x = [s[rows + j] * b[j] for j in range(cols)]
            delta = sp.Matrix([[s[i] * s[rows + j] * (1 - 2 * w[i, j]) * D[i, j]
                                for j in range(cols)] for i in range(rows)])
            gap = (sum(a[i] * D[i, j] * b[j] for i in range(rows) for j in range(cols))
                   - sum(y[i] * delta[i, j] * x[j] for i in range(rows) for j in range(cols)))
            verdict = verify_nonnegative(gap)
            if not verdict.passed:
                return _combine([(f"{rows}x{cols}, signs {s}", verdict)])
        parts.append((f"{rows}x{cols}: every sign pattern of x and y",
                      Verdict(True, 0.0, f"{2 ** (rows + cols)} patterns termwise >= 0")))
    return _combine(parts, "w_ij in [0, 1] covers every |Δ_ij| <= D_ij; ||D||_2 = max |y|^T D|x|")


def _petersen_symbols():
    n = sp.Symbol("n", integer=True, positive=True)
    Delta, X, M = (sp.MatrixSymbol(name, n, n) for name in (r"\Delta", "X", "M"))
    mu, rho, alpha = sp.symbols("mu rho alpha", positive=True)
    return n, Delta, X, M, mu, rho, alpha


def _st_petersen() -> tuple[Statement, ...]:
    n, Delta, X, M, mu, rho, alpha = _petersen_symbols()
    I = sp.Identity(n)
    return (
        Statement(Delta * X + X * Delta.T, "⪯", mu * rho**2 * I + X * X / mu,
                  r"certificate $G G^T + \mu(\rho^2 I - \Delta\Delta^T)$, "
                  r"$G = \sqrt\mu\,\Delta - X/\sqrt\mu$"),
        Statement(r"\begin{bmatrix} M + \alpha X + \mu\rho^2 I & X \\ X & -\mu I \end{bmatrix}"
                  r"\preceq 0", "⇔", M + alpha * X + mu * rho**2 * I + X * X / mu,
                  r"$\preceq 0$ (Schur, $\mu > 0$)"),
    )


@_register(
    "direct_petersen_step",
    "Erratum E23 (the synthesis): Petersen's lemma for the ball ||A - A_hat||_2 <= rho, the "
    "robust LMI of robustlmi.direct",
    KIND_CERTIFICATE,
    "ΔX + XΔ^T ⪯ μρ²I + XX/μ for μ > 0 and ΔΔ^T ⪯ ρ²I (Gram certificate (√μΔ - X/√μ)(.)^T "
    "plus the assumed μ(ρ²I - ΔΔ^T)), general n and n = 2, 3; the closed loop over the ball "
    "is the centre's plus ΔX + XΔ^T; and [[M + αX + μρ²I, X], [X, -μI]] ⪯ 0 ⇔ "
    "M + αX + μρ²I + XX/μ ⪯ 0 (Schur complement, general n and n = 2).",
    _st_petersen,
)
def _v_petersen() -> Verdict:
    n, Delta, X, M, mu, rho, alpha = _petersen_symbols()
    I = sp.Identity(n)
    reason = "||Δ||_2 <= ρ ⇔ ΔΔ^T ⪯ ρ² I"
    parts = [("general n: the bound", verify_psd_certificate(
        Delta * X + X * Delta.T, mu * rho**2 * I + X * X / mu,
        gram=[(1, sp.sqrt(mu) * Delta - X / sp.sqrt(mu))],
        assumed=[(mu, rho**2 * I - Delta * Delta.T, reason)], symmetric=[X]))]
    for size in (2, 3):
        Dn = symbolic_matrix("e", size, size)
        Xn = symbolic_matrix("x", size, size, symmetric=True)
        In = sp.eye(size)
        parts.append((f"n={size}: the bound", verify_psd_certificate(
            Dn * Xn + Xn * Dn.T, mu * rho**2 * In + Xn * Xn / mu,
            gram=[(1, sp.sqrt(mu) * Dn - Xn / sp.sqrt(mu))],
            assumed=[(mu, rho**2 * In - Dn * Dn.T, reason)])))
    # the closed loop of A_hat + Δ: He((A_hat + Δ)X - BY) = He(A_hat X - BY) + ΔX + XΔ^T
    Ah, Bs, Y = sp.MatrixSymbol(r"\hat A", n, n), sp.MatrixSymbol("B", n, 1), sp.MatrixSymbol(
        "Y", 1, n)
    closed = (Ah + Delta) * X - Bs * Y
    centre = Ah * X - Bs * Y
    parts.append(("general n: the ball's closed loop", verify_equality(
        closed + closed.T, centre + centre.T + Delta * X + X * Delta.T, symmetric=[X])))
    rows = [[M + alpha * X + mu * rho**2 * I, X], [X, -mu * I]]
    parts.append(("general n: Schur complement", verify_schur_complement(
        rows, 1, M + alpha * X + mu * rho**2 * I + X * X / mu, symmetric=[X, M])))
    Mn = symbolic_matrix("m", 2, 2, symmetric=True)
    Xn = symbolic_matrix("x", 2, 2, symmetric=True)
    block = sp.BlockMatrix([[Mn + alpha * Xn + mu * rho**2 * sp.eye(2), Xn],
                            [Xn, -mu * sp.eye(2)]]).as_explicit()
    parts.append(("n=2: Schur complement", verify_schur_complement(
        block, 2, Mn + alpha * Xn + mu * rho**2 * sp.eye(2) + Xn * Xn / mu, method="cancel")))
    return _combine(parts, "Petersen's lemma: the converse (losslessness) is the S-lemma")


def _st_change() -> tuple[Statement, ...]:
    n = sp.Symbol("n", integer=True, positive=True)
    A, X = sp.MatrixSymbol("A", n, n), sp.MatrixSymbol("X", n, n)
    B, K = sp.MatrixSymbol("B", n, sp.Symbol("m")), sp.MatrixSymbol("K", sp.Symbol("m"), n)
    closed = A - B * K
    return (
        Statement(closed * X + X * closed.T, "=", r"A X - B Y + (A X - B Y)^T", r"$Y = K X$"),
        Statement(r"P (A_{cl} X + X A_{cl}^T + \alpha X) P", "=",
                  r"P A_{cl} + A_{cl}^T P + \alpha P",
                  r"$P = X^{-1}$: congruence by $P \succ 0$ keeps $\preceq 0$"),
    )


@_register(
    "direct_change_of_variables",
    "Erratum E23 (the synthesis): the variables Y = K X of robustlmi.direct and the rate "
    "comparable with robust RL's alpha",
    KIND_IDENTITY,
    "(A - BK)X + X(A - BK)^T = AX - BY + (AX - BY)^T for Y = KX (general n, X symmetric); "
    "P(A_cl X + X A_cl^T + αX)P = P A_cl + A_cl^T P + αP for P = X^{-1} (general n, the "
    "difference written in PX - I and XP - I; n = 2 with the explicit inverse), a congruence "
    "by the invertible P, so one side is ⪯ 0 iff the other is.",
    _st_change,
)
def _v_change() -> Verdict:
    n, m = sp.Symbol("n", integer=True, positive=True), sp.Symbol("m", integer=True,
                                                                    positive=True)
    A, X = sp.MatrixSymbol("A", n, n), sp.MatrixSymbol("X", n, n)
    B, K = sp.MatrixSymbol("B", n, m), sp.MatrixSymbol("K", m, n)
    closed = A - B * K
    Y = K * X
    parts = [("general n: Y = K X", verify_equality(
        closed * X + X * closed.T, A * X - B * Y + (A * X - B * Y).T, symmetric=[X]))]
    alpha = sp.Symbol("alpha", real=True)
    P = sp.MatrixSymbol("P", n, n)
    I = sp.Identity(n)
    # general n: the difference is (PX - I) and (XP - I) terms, zero for P = X^{-1}
    parts.append(("general n: congruence, up to terms in PX - I and XP - I", verify_equality(
        P * (closed * X + X * closed.T + alpha * X) * P - (P * closed + closed.T * P
                                                            + alpha * P),
        P * closed * (X * P - I) + (P * X - I) * closed.T * P + alpha * (P * X - I) * P,
        symmetric=[X, P])))
    An, Bn, Kn = symbolic_matrix("a", 2, 2), symbolic_matrix("b", 2, 1), symbolic_matrix(
        "k", 1, 2)
    Xn = symbolic_matrix("x", 2, 2, symmetric=True)
    Pn, cl = Xn.inv(), An - Bn * Kn
    parts.append(("n=2, m=1: congruence by the explicit P = X^-1", verify_equality(
        Pn * (cl * Xn + Xn * cl.T + alpha * Xn) * Pn, Pn * cl + cl.T * Pn + alpha * Pn,
        method="cancel")))
    return _combine(parts)
