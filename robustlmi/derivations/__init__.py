r"""Symbolic verification of every derivation in Ngo & Godtliebsen (a sympy registry).

This package is a self-contained registry of *checks*. Each check restates one step of the
paper (an ``=`` line, an ``⪯`` line, a Schur-complement equivalence, or one of the errata of
the docs' errata page, ``docs/errata.md``) as a sympy statement and verifies it:

* **Equalities** are proved by expanding ``lhs - rhs`` to zero, with generic symbolic
  matrices (every entry a free symbol) at ``n = 2`` and ``n = 3`` and, where plain
  matrix-symbol algebra suffices, with :class:`sympy.MatrixSymbol` for general ``n``.
* **Matrix inequalities** ``L ⪯ U`` are proved by exhibiting a certificate
  ``U - L = Σ_k w_k G_k G_k^T + Σ_l v_l S_l`` whose identity is checked symbolically; the
  Gram terms ``G G^T`` are PSD by construction, the weights are proved non-negative from the
  symbol assumptions, and every ``S_l`` is a hypothesis proved by another check.
* **Orthant (sign-pattern) inequalities** ``x^T L x ≤ x^T U x`` are proved termwise: with
  ``x_i = s_i t_i``, ``t_i ≥ 0`` and every interval written with non-negative slack symbols,
  the expanded difference is a sum of monomials each provably non-negative.
* **Schur complements** are proved by the congruence
  ``T^T M T = diag(U - S^T W^{-1} S, W)`` with ``T`` unit lower-triangular.
* The one step that is not an algebraic identity (Perron–Frobenius for ``β = ||D||_2``) is
  a seeded randomized numerical check and carries ``kind="numeric-randomized"``.

Run ``python -m robustlmi.derivations`` to verify all checks; the last line of the output
is ``N passed, M failed``. ``--latex PATH`` writes the statements as a Markdown page with
LaTeX math, ``--only NAME`` runs a single check.

The package imports only the standard library, NumPy and SymPy (no other ``robustlmi``
module), so the derivations can be audited independently of the implementation. Its modules:

* :mod:`~robustlmi.derivations.framework` (check kinds, :class:`Verdict`, :class:`Check`,
  registration), :mod:`~robustlmi.derivations.problem` (:class:`SymbolicProblem`),
  :mod:`~robustlmi.derivations.verify` (the ``verify_*`` helpers, :func:`maximize_symbolic`)
  and :mod:`~robustlmi.derivations.lines` (the transcribed proof lines of Theorems 1 and 2);
* one module per lemma, theorem or group of errata, each registering its checks, in paper
  order: :mod:`~robustlmi.derivations.lemma1`, :mod:`~robustlmi.derivations.lemma2`,
  :mod:`~robustlmi.derivations.beta`, :mod:`~robustlmi.derivations.theorem1`,
  :mod:`~robustlmi.derivations.lemma3`, :mod:`~robustlmi.derivations.theorem2`,
  :mod:`~robustlmi.derivations.alpha_bounds`, :mod:`~robustlmi.derivations.completing_square`,
  :mod:`~robustlmi.derivations.critic_errata`, :mod:`~robustlmi.derivations.glucose_sign`,
  :mod:`~robustlmi.derivations.saturation`, :mod:`~robustlmi.derivations.vertex_mode`,
  :mod:`~robustlmi.derivations.entrywise_mode`, :mod:`~robustlmi.derivations.direct_design`;
* :mod:`~robustlmi.derivations.registry` (:data:`CHECKS` in that order, :func:`run_all`),
  :mod:`~robustlmi.derivations.markdown` (the page ``docs/derivations.md``) and
  :mod:`~robustlmi.derivations.cli` (the command line).

Everything public is importable from ``robustlmi.derivations`` itself.

Notes
-----
Equation numbers are those of the numbered displays of ``paper/robust-rl-lmi.tex`` counted
in order (``equation`` environments; ``equation*`` displays are unnumbered), followed by the
LaTeX label in brackets, e.g. Eq. (32) [Eq:Lyapunov]. "Erratum Ek" means entry Ek of the
errata page of the docs, ``docs/errata.md``. In the proofs the paper writes both
:math:`\bar P_i` and :math:`\hat P_i` for the estimated kernel; both are :math:`\hat P` here.
Matrix names follow the paper: ``A, B, K_i, K_{i+1}, P, P_hat, dP (ΔP), Q, R``.

References
----------
.. [1] P. D. Ngo and F. Godtliebsen, "Data-Driven Robust Control Using Reinforcement
   Learning", ``paper/robust-rl-lmi.tex``.
.. [2] The errata page of the documentation, ``docs/errata.md`` (corrections to [1]).
"""

from __future__ import annotations

from .cli import main
from .framework import (
    KIND_CERTIFICATE,
    KIND_ERRATUM,
    KIND_IDENTITY,
    KIND_NUMERIC,
    KIND_SCHUR,
    KIND_TERMWISE,
    KINDS,
    Check,
    CheckResult,
    Statement,
    Verdict,
)
from .lines import theorem1_lines, theorem2_lines
from .markdown import render_markdown
from .problem import SIZES as SIZES
from .problem import SymbolicProblem, symbolic_matrix, symbolic_problem
from .problem import _blocks as _blocks  # private: the tests build wrong statements with it
from .registry import CHECKS, get_check, run_all
from .theorem1 import _general_block as _general_block  # private, as _blocks
from .theorem1 import _general_block_rows as _general_block_rows  # private, as _blocks
from .theorem1 import gain_bound_lmi, theorem1_lmi
from .theorem2 import theorem2_lmi
from .verify import (
    maximize_symbolic,
    verify_equality,
    verify_nonnegative,
    verify_psd_certificate,
    verify_schur_complement,
)

__all__ = [
    "CHECKS",
    "KINDS",
    "KIND_CERTIFICATE",
    "KIND_ERRATUM",
    "KIND_IDENTITY",
    "KIND_NUMERIC",
    "KIND_SCHUR",
    "KIND_TERMWISE",
    "Check",
    "CheckResult",
    "Statement",
    "SymbolicProblem",
    "Verdict",
    "gain_bound_lmi",
    "get_check",
    "main",
    "maximize_symbolic",
    "render_markdown",
    "run_all",
    "symbolic_matrix",
    "symbolic_problem",
    "theorem1_lines",
    "theorem1_lmi",
    "theorem2_lines",
    "theorem2_lmi",
    "verify_equality",
    "verify_nonnegative",
    "verify_psd_certificate",
    "verify_schur_complement",
]
