"""Checks of entrywise mode, the per-entry relaxation of the robust decrease over the box.

* ``entrywise_splits_the_box``: with ``V = B (K_i - Θ K+) + (α/2) I`` the A-free decrease form
  of vertex mode is ``F(P_hat + dP) = F(P_hat) + dP V + V^T dP``, and over the box
  ``dP V + V^T dP = Σ_ij δ_ij D_ij (e_i v_j^T + v_j e_i^T)`` (``v_j^T`` the rows of ``V``);
* ``entrywise_young_bound``: ``δ (e v^T + v e^T) ⪯ λ e e^T + v v^T / λ`` for ``|δ| <= 1``,
  ``λ > 0``;
* ``entrywise_collects_rows_and_columns``: the bounds summed over the ordered pairs are
  ``diag(a) + V^T diag(b) V``, ``a_i = Σ_j D_ij λ_ij``, ``b_j = Σ_i D_ij / λ_ij``;
* ``entrywise_harmonic_cone``: ``Σ_i σ_i <= c`` and ``σ_i x_i >= c^2`` imply ``c Σ_i 1/x_i <= 1``,
  and the Schur complement of the bordered LMI of order ``n + |J|``;
* ``matrix_cube_bounds_the_box``: ``X ⪰ ±F`` implies ``δ F ⪯ X`` for ``|δ| <= 1``.

These are the steps of :class:`robustlmi.lmi.EntrywiseLMI` and
:class:`robustlmi.lmi.MatrixCubeLMI`.
"""

from __future__ import annotations

import sympy as sp

from .framework import KIND_CERTIFICATE, KIND_IDENTITY, Statement, Verdict, _combine, _register
from .problem import _G, symbolic_matrix
from .verify import (
    verify_equality,
    verify_nonnegative,
    verify_psd_certificate,
    verify_schur_complement,
)
from .vertex_mode import _vertex_lmi

__all__: list[str] = []


def _unit(n: int, i: int) -> sp.Matrix:
    e = sp.zeros(n, 1)
    e[i] = 1
    return e


def _st_split() -> tuple[Statement, ...]:
    g = _G()
    Theta = sp.MatrixSymbol(r"\Theta", g.m, g.m)
    dP = sp.MatrixSymbol(r"\Delta P", g.n, g.n)
    V = g.B * (g.K_i - Theta * g.K_next) + g.alpha / 2 * sp.Identity(g.n)
    return (
        Statement(_vertex_lmi(g, g.P + dP, Theta), "=",
                  _vertex_lmi(g, g.P, Theta) + dP * V + V.T * dP,
                  r"$V = B(K_i - \Theta K_{i+1}) + \tfrac{\alpha}{2} I$: affine in $P$"),
        Statement(r"\Delta P V + V^T \Delta P", "=",
                  r"\sum_{i,j} \delta_{ij} D_{ij} (e_i v_j^T + v_j e_i^T)",
                  r"$\Delta P_{ij} = \delta_{ij} D_{ij}$, $|\delta_{ij}| \le 1$, "
                  r"$\delta_{ij} = \delta_{ji}$; $v_j^T$ the rows of $V$"),
    )


@_register(
    "entrywise_splits_the_box",
    "Entrywise mode (robustlmi.lmi.EntrywiseLMI): the A-free decrease form of vertex mode "
    "split into its value at P_hat and one term per ordered pair (i, j) of the box",
    KIND_IDENTITY,
    "(i) F(P_hat + dP) = F(P_hat) + dP V + V^T dP with V = B(K_i - ΘK+) + (α/2) I (general n, "
    "any Θ); (ii) for symmetric dP with entries δ_ij D_ij, dP V + V^T dP = Σ_ij δ_ij D_ij "
    "(e_i v_j^T + v_j e_i^T), v_j^T the rows of V (n = 2 and n = 3, every entry uncertain).",
    _st_split,
)
def _v_split() -> Verdict:
    g = _G()
    Theta = sp.MatrixSymbol(r"\Theta", g.m, g.m)
    dP = sp.MatrixSymbol(r"\Delta P", g.n, g.n)
    V = g.B * (g.K_i - Theta * g.K_next) + g.alpha / 2 * sp.Identity(g.n)
    parts = [("F(P_hat + dP) = F(P_hat) + dP V + V^T dP (general n, any Θ)",
              verify_equality(_vertex_lmi(g, g.P + dP, Theta),
                              _vertex_lmi(g, g.P, Theta) + dP * V + V.T * dP,
                              symmetric=tuple(g.symmetric) + (dP,)))]
    for n in (2, 3):
        V_n = symbolic_matrix("v", n, n)
        delta = symbolic_matrix("delta", n, n, symmetric=True)
        D = symbolic_matrix("d", n, n, symmetric=True)
        dP_n = delta.multiply_elementwise(D)
        pairs = sp.zeros(n, n)
        for i in range(n):
            for j in range(n):
                v_j = V_n[j, :].T
                e_i = _unit(n, i)
                pairs += delta[i, j] * D[i, j] * (e_i * v_j.T + v_j * e_i.T)
        parts.append((f"n={n}: dP V + V^T dP = Σ_ij δ_ij D_ij (e_i v_j^T + v_j e_i^T)",
                      verify_equality(dP_n * V_n + V_n.T * dP_n, pairs)))
    return _combine(parts)


def _st_young() -> tuple[Statement, ...]:
    return (
        Statement(r"\delta (e v^T + v e^T)", "⪯", r"\lambda e e^T + \lambda^{-1} v v^T",
                  r"$|\delta| \le 1$, $\lambda > 0$; certificate "
                  r"$\tfrac{1+\delta}{2} G_- G_-^T + \tfrac{1-\delta}{2} G_+ G_+^T$, "
                  r"$G_\mp = \sqrt\lambda e \mp v / \sqrt\lambda$"),
    )


@_register(
    "entrywise_young_bound",
    "Entrywise mode: one Young inequality per ordered pair, valid for every δ of [-1, 1]",
    KIND_CERTIFICATE,
    "δ(e v^T + v e^T) ⪯ λ e e^T + v v^T/λ for λ > 0, written for δ = (a - b)/(a + b), a, b > 0 "
    "(every δ in (-1, 1); [-1, 1] by continuity) and multiplied by a + b > 0: (a - b)(e v^T + "
    "v e^T) ⪯ (a + b)(λ e e^T + v v^T/λ), certificate a G_- G_-^T + b G_+ G_+^T with G_∓ = √λ e "
    "∓ v/√λ (general n with MatrixSymbol vectors, and n = 2, 3 with entries).",
    _st_young,
)
def _v_young() -> Verdict:
    lam = sp.Symbol("lambda", positive=True)
    a, b = sp.symbols("a b", positive=True)  # δ = (a - b)/(a + b), times a + b > 0
    nn = sp.Symbol("n", integer=True, positive=True)
    vectors = [("general n", sp.MatrixSymbol("e", nn, 1), sp.MatrixSymbol("v", nn, 1))]
    vectors += [(f"n={n}", symbolic_matrix("e", n, 1), symbolic_matrix("v", n, 1))
                for n in (2, 3)]
    parts = []
    for label, e, v in vectors:
        minus = sp.sqrt(lam) * e - v / sp.sqrt(lam)
        plus = sp.sqrt(lam) * e + v / sp.sqrt(lam)
        parts.append((label, verify_psd_certificate(
            (a - b) * (e * v.T + v * e.T), (a + b) * (lam * e * e.T + v * v.T / lam),
            gram=[(a, minus), (b, plus)])))
    return _combine(parts)


def _st_collect() -> tuple[Statement, ...]:
    return (
        Statement(r"\sum_{i,j} D_{ij} \big(\lambda_{ij} e_i e_i^T + \lambda_{ij}^{-1} v_j v_j^T"
                  r"\big)", "=", r"\operatorname{diag}(a) + V^T \operatorname{diag}(b) V",
                  r"$a_i = \sum_j D_{ij}\lambda_{ij}$, $b_j = \sum_i D_{ij}/\lambda_{ij}$"),
    )


@_register(
    "entrywise_collects_rows_and_columns",
    "Entrywise mode: the per-pair Young bounds collect into diag(a) + V^T diag(b) V",
    KIND_IDENTITY,
    "Σ_ij D_ij (λ_ij e_i e_i^T + v_j v_j^T/λ_ij) = diag(a) + V^T diag(b) V with a_i = Σ_j "
    "D_ij λ_ij and b_j = Σ_i D_ij/λ_ij, v_j^T the rows of V (n = 2 and n = 3, every ordered "
    "pair).",
    _st_collect,
)
def _v_collect() -> Verdict:
    parts = []
    for n in (2, 3):
        V = symbolic_matrix("v", n, n)
        D = symbolic_matrix("d", n, n, symmetric=True)
        lam = sp.Matrix(n, n, lambda i, j: sp.Symbol(f"lambda_{i}{j}", positive=True))
        total = sp.zeros(n, n)
        for i in range(n):
            for j in range(n):
                v_j = V[j, :].T
                e_i = _unit(n, i)
                total += D[i, j] * (lam[i, j] * e_i * e_i.T + v_j * v_j.T / lam[i, j])
        a = [sum(D[i, j] * lam[i, j] for j in range(n)) for i in range(n)]
        b = [sum(D[i, j] / lam[i, j] for i in range(n)) for j in range(n)]
        collected = sp.diag(*a) + V.T * sp.diag(*b) * V
        parts.append((f"n={n}", verify_equality(total, collected)))
    return _combine(parts)


def _st_harmonic() -> tuple[Statement, ...]:
    return (
        Statement(r"c - c^2 \sum_i x_i^{-1}", "=",
                  r"\big(c - \sum_i \sigma_i\big) + \sum_i x_i^{-1} (\sigma_i x_i - c^2)",
                  r"both brackets $\ge 0$ by the cones, so $c\, b \le 1$ with "
                  r"$b = \sum_i x_i^{-1}$, $x_i = \lambda_i / D_i$"),
        Statement(r"\begin{bmatrix} N & V_J^T \\ V_J & -\operatorname{diag}(c) \end{bmatrix}"
                  r"\preceq 0", "⇔", r"N + V_J^T \operatorname{diag}(c)^{-1} V_J \preceq 0",
                  r"Schur complement, $c > 0$; with $c_j \le 1/b_j$ it implies "
                  r"$N + V^T \operatorname{diag}(b) V \preceq 0$"),
    )


@_register(
    "entrywise_harmonic_cone",
    "Entrywise mode: the second-order cones encode c_j <= 1/b_j, and the bordered LMI of order "
    "n + |J| is the Schur complement of the bound",
    KIND_CERTIFICATE,
    "(i) c - c^2 Σ 1/x_i = (c - Σ σ_i) + Σ (σ_i x_i - c^2)/x_i for c, x_i > 0 (3 terms), so "
    "Σ σ_i <= c and σ_i x_i >= c^2 give c Σ 1/x_i <= 1, the slack form termwise non-negative; "
    "(ii) [[N, V^T], [V, -diag(c)]] ⪯ 0 iff N + V^T diag(c)^{-1} V ⪯ 0 (n = 2, c > 0); "
    "(iii) V^T diag(1/c) V - V^T diag(b) V = V^T diag(1/c - b) V with 1/c - b >= 0.",
    _st_harmonic,
)
def _v_harmonic() -> Verdict:
    c = sp.Symbol("c", positive=True)
    x = sp.symbols("x1:4", positive=True)
    sigma = sp.symbols("sigma1:4", real=True)
    parts = [("c - c^2 Σ 1/x_i identity",
              verify_equality(sp.Matrix([c - c ** 2 * sum(1 / xi for xi in x)]),
                              sp.Matrix([(c - sum(sigma))
                                         + sum((s * xi - c ** 2) / xi
                                               for s, xi in zip(sigma, x, strict=True))])))]
    slack = sp.Symbol("s0", nonnegative=True)
    rest = sp.symbols("r1:4", nonnegative=True)
    # with the slacks s0 = c - Σσ and r_i = σ_i x_i - c^2 the right side is termwise >= 0
    parts.append(("slack form termwise >= 0",
                  verify_nonnegative(slack + sum(r / xi for r, xi in zip(rest, x, strict=True)))))
    n = 2
    N = symbolic_matrix("n", n, n, symmetric=True)
    V = symbolic_matrix("v", n, n)
    c_vec = sp.symbols("c1:3", positive=True)
    block = sp.BlockMatrix([[N, V.T], [V, -sp.diag(*c_vec)]]).as_explicit()
    parts.append(("Schur complement of the bordered LMI (n = 2)",
                  verify_schur_complement(block, n, N + V.T * sp.diag(*[1 / ci for ci in c_vec])
                                          * V, definite="negative")))
    gap = sp.symbols("g1:3", nonnegative=True)  # 1/c_j - b_j >= 0
    b_vec = [1 / ci - gi for ci, gi in zip(c_vec, gap, strict=True)]
    parts.append(("V^T diag(1/c) V ⪰ V^T diag(b) V when b_j <= 1/c_j",
                  verify_psd_certificate(V.T * sp.diag(*b_vec) * V,
                                         V.T * sp.diag(*[1 / ci for ci in c_vec]) * V,
                                         gram=[(gi, V[j, :].T) for j, gi in enumerate(gap)])))
    return _combine(parts)


def _st_cube() -> tuple[Statement, ...]:
    return (
        Statement(r"\delta F", "⪯", "X",
                  r"$X \succeq \pm F$, $|\delta| \le 1$: $X - \delta F = "
                  r"\tfrac{1+\delta}{2}(X - F) + \tfrac{1-\delta}{2}(X + F)$"),
    )


@_register(
    "matrix_cube_bounds_the_box",
    "Matrix-cube relaxation (robustlmi.lmi.MatrixCubeLMI): X ⪰ F and X ⪰ -F bound δF on the "
    "interval, so F(P_hat) + Σ_k X_k ⪯ 0 implies F(P) ⪯ 0 on the box",
    KIND_CERTIFICATE,
    "(a + b)(X - δF) = a (X - F) + b (X + F) for δ = (a - b)/(a + b), a, b > 0 (every δ in "
    "(-1, 1)), with X - F and X + F assumed PSD (the cube's LMIs); general n (MatrixSymbol) and "
    "n = 2.",
    _st_cube,
)
def _v_cube() -> Verdict:
    a, b = sp.symbols("a b", positive=True)  # δ = (a - b)/(a + b), times a + b > 0
    nn = sp.Symbol("n", integer=True, positive=True)
    parts = []
    for label, X, F in (("general n", sp.MatrixSymbol("X", nn, nn), sp.MatrixSymbol("F", nn, nn)),
                        ("n=2", symbolic_matrix("x", 2, 2, symmetric=True),
                         symbolic_matrix("f", 2, 2, symmetric=True))):
        symmetric = [X, F] if label == "general n" else []
        parts.append((label, verify_psd_certificate(
            (a - b) * F, (a + b) * X,
            assumed=[(a, X - F, "X - F ⪰ 0 (cube LMI)"), (b, X + F, "X + F ⪰ 0 (cube LMI)")],
            symmetric=symmetric)))
    return _combine(parts)

