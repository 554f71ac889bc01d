"""Checks of ``β = ||D||_2`` (erratum E7) and of the box's vertex test (erratum E8).

* ``beta_quadratic_form_bound`` and ``beta_norm_exact``: ``ΔPΔP^T ⪯ β²I`` for every
  ``|ΔP| <= D``, as used in Eqs. (40)-(42) (the Perron–Frobenius step is the registry's only
  seeded numerical check);
* ``box_positive_definite_vertices``: erratum E8, every ``P`` of the box is positive definite
  when the box's vertices are.
"""

from __future__ import annotations

import itertools

import numpy as np
import sympy as sp

from .framework import KIND_NUMERIC, KIND_TERMWISE, Statement, Verdict, _combine, _register
from .problem import _SEED, _scalar, _vector, symbolic_matrix
from .verify import verify_equality, verify_nonnegative

__all__: list[str] = []


def _split_interval(n: int) -> tuple[sp.Matrix, sp.Matrix]:
    """``dP = A+ - A-`` and ``D = A+ + A-`` with symmetric non-negative ``A±``.

    Every symmetric ``dP`` with ``|dP| <= D`` has this form: ``A± = (D ± dP)/2 >= 0``.
    """
    Ap = symbolic_matrix("ap", n, n, symmetric=True, nonnegative=True)
    Am = symbolic_matrix("am", n, n, symmetric=True, nonnegative=True)
    return Ap - Am, Ap + Am


def _st_beta() -> tuple[Statement, ...]:
    return (
        Statement(
            r"\left|x^T \Delta P\, x\right|",
            "≤",
            r"|x|^T D\, |x|",
            r"for symmetric $|\Delta P_{ij}| \le D_{ij}$",
        ),
        Statement(r"|x|^T D |x|", "≤", r"\|D\|_2 \|x\|^2"),
        Statement(r"\|\Delta P\|_2", "≤", r"\|D\|_2 = \beta", r"attained by $\Delta P = D$"),
    )


@_register(
    "beta_quadratic_form_bound",
    "Erratum E7 (beta = ||D||_2, exact); paper: beta 'estimated using mu analysis' (text after "
    "Eq. (21)); used as ΔPΔP^T ⪯ β²I in Eqs. (40)-(42)",
    KIND_TERMWISE,
    "|x^T dP x| <= |x|^T D |x| for every symmetric dP with |dP_ij| <= D_ij, proved termwise "
    "on every closed orthant (n = 2, 3).",
    _st_beta,
)
def _v_beta_quadratic_form_bound() -> Verdict:
    parts = []
    for n in (2, 3):
        dP, D = _split_interval(n)
        t = _vector("t", n, nonnegative=True)
        count, failures = 0, []
        for s in itertools.product((1, -1), repeat=n):
            x = sp.Matrix([s[i] * t[i] for i in range(n)])
            absform = _scalar(t.T * D * t)  # |x| = t on this orthant
            form = _scalar(x.T * dP * x)
            for sign in (1, -1):
                v = verify_nonnegative(absform - sign * form)
                count += 1
                if not v.passed:
                    failures.append((s, sign, v))
        ok = not failures
        parts.append(
            (
                f"n={n}: {2**n} orthants x (±)",
                Verdict(
                    ok,
                    0.0 if ok else float(len(failures)),
                    f"{count} termwise proofs" if ok else f"failed: {failures[0]}",
                ),
            )
        )
    return _combine(parts, "dP = A+ - A-, D = A+ + A- with A± >= 0 symmetric; x = s∘t, t >= 0")


@_register(
    "beta_norm_exact",
    "Erratum E7; ΔP_i ΔP_i^T ⪯ β² I used in Theorem 1, Eqs. (40)-(42)",
    KIND_NUMERIC,
    "Randomized (seeded) check of ||dP||_2 <= || |dP| ||_2 <= ||D||_2 = λ_max(D) "
    "(Perron–Frobenius) and β²I - dP dP^T ⪰ 0, attained by dP = D.",
    _st_beta,
)
def _v_beta_norm_exact() -> Verdict:
    rng = np.random.default_rng(_SEED)
    worst = 0.0
    trials = 0
    for n in range(2, 7):
        for _ in range(200):
            D = np.abs(rng.standard_normal((n, n))) * rng.uniform(0.01, 10.0)
            D = (D + D.T) / 2
            if rng.uniform() < 0.5:
                S = rng.choice([-1.0, 1.0], size=(n, n))  # a vertex of the box
                S = np.triu(S) + np.triu(S, 1).T
            else:
                S = rng.uniform(-1.0, 1.0, size=(n, n))
                S = np.triu(S) + np.triu(S, 1).T
            dP = S * D
            beta = np.linalg.norm(D, 2)
            lam = np.linalg.eigvalsh(D)
            tol = 1e-12 * max(beta, 1.0)
            worst = max(
                worst,
                np.linalg.norm(dP, 2) - np.linalg.norm(np.abs(dP), 2) - tol,
                np.linalg.norm(np.abs(dP), 2) - beta - tol,
                abs(beta - lam[-1]) - tol,  # Perron–Frobenius: ||D||_2 = λ_max(D)
                -np.linalg.eigvalsh(beta**2 * np.eye(n) - dP @ dP.T).min() - 1e3 * tol * beta,
            )
            trials += 1
    ok = worst <= 0.0
    return Verdict(
        ok,
        0.0 if ok else float(worst),
        f"numeric-randomized (seed {_SEED}): {trials} samples, n = 2..6, half of them box "
        f"vertices; worst violation {worst:.3g} (<= 0 means none). The bound is attained: "
        "dP = D is admissible and ||D||_2 = beta, so beta = ||D||_2 is exact.",
    )


def _st_box_vertices() -> tuple[Statement, ...]:
    return (
        Statement(
            r"\min_{|\Delta P_{ij}| \le D_{ij}} x^T (\hat P + \Delta P) x",
            "=",
            r"x^T (\hat P - T_s D T_s) x",
            r"on the orthant $x = s \circ t$, $t \ge 0$, $T_s = \operatorname{diag}(s)$",
        ),
        Statement(
            r"\min_{P \in \hat P \pm D} \lambda_{\min}(P)",
            "=",
            r"\min_{s} \lambda_{\min}(\hat P - T_s D T_s)",
            "Rohn's vertex test (exact erratum-8 check)",
        ),
    )


@_register(
    "box_positive_definite_vertices",
    "Erratum E8 (every P in the box positive definite), exact form used by "
    "robust_policy_update when λ_min(P_hat) > β fails; Rohn (1994)",
    KIND_TERMWISE,
    "On each closed orthant x = s∘t, t >= 0: x^T T_s D T_s x = t^T D t; the form "
    "x^T dP x + t^T D t is termwise non-negative for every admissible dP; and dP = -T_s D T_s "
    "is admissible. So the orthant's worst member of the box is P_hat - T_s D T_s (n = 2, 3).",
    _st_box_vertices,
)
def _v_box_positive_definite_vertices() -> Verdict:
    parts = []
    for n in (2, 3):
        dP, D = _split_interval(n)
        t = _vector("t", n, nonnegative=True)
        failures, count = [], 0
        for s in itertools.product((1, -1), repeat=n):
            T = sp.diag(*s)
            x = T * t
            worst = -T * D * T
            identity = verify_equality(_scalar(x.T * T * D * T * x), _scalar(t.T * D * t))
            gap = verify_nonnegative(_scalar(x.T * dP * x) - _scalar(x.T * worst * x))
            admissible = all(
                sp.simplify(sp.Abs(worst[i, j]) - D[i, j]) == 0
                for i in range(n) for j in range(n)
            )
            count += 3
            for label, ok in (("identity", identity.passed), ("gap >= 0", gap.passed),
                              ("admissible", admissible)):
                if not ok:
                    failures.append((s, label))
        ok = not failures
        parts.append((f"n={n}: {2**n} orthants x 3 statements",
                      Verdict(ok, 0.0 if ok else float(len(failures)),
                              f"{count} proofs" if ok else f"failed: {failures[0]}")))
    return _combine(parts, "dP = A+ - A-, D = A+ + A- with A± >= 0 symmetric; x = s∘t, t >= 0")
