"""The framework of the registry: check kinds, result types, :class:`Check` and registration.

A check is a :class:`Check`: a name, a reference into the paper, a kind (one of
:data:`KINDS`), a one-sentence summary, a builder of the displayable :class:`Statement`
objects and a verifier returning a :class:`Verdict`. The section modules
(:mod:`robustlmi.derivations.lemma1` ... :mod:`robustlmi.derivations.vertex_mode`) register
their checks with the private decorator ``_register``; :mod:`robustlmi.derivations.registry`
collects them in paper order.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import sympy as sp

__all__ = [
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
    "Verdict",
]

KIND_IDENTITY = "symbolic-identity"
KIND_CERTIFICATE = "symbolic-certificate"
KIND_TERMWISE = "symbolic-termwise"
KIND_SCHUR = "symbolic-schur"
KIND_NUMERIC = "numeric-randomized"
KIND_ERRATUM = "erratum"
KINDS = (
    KIND_IDENTITY,
    KIND_CERTIFICATE,
    KIND_TERMWISE,
    KIND_SCHUR,
    KIND_NUMERIC,
    KIND_ERRATUM,
)


# --------------------------------------------------------------------------------------
# Result types
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Verdict:
    """Outcome of one verification helper.

    Parameters
    ----------
    passed : bool
        Whether the statement was proved.
    residual : float
        0.0 when proved. Otherwise a magnitude of the failure: the Frobenius norm of
        ``lhs - rhs`` at a seeded random point for equalities, or the number of monomials
        that are not provably non-negative for termwise inequalities.
    detail : str
        Human-readable explanation.
    """

    passed: bool
    residual: float
    detail: str = ""

    def __bool__(self) -> bool:
        return self.passed


@dataclass(frozen=True)
class CheckResult:
    """Result of running one registered :class:`Check`.

    Parameters
    ----------
    name, reference, kind : str
        Copied from the check.
    passed : bool
        Whether every part of the check was proved.
    residual : float
        See :class:`Verdict`; 0.0 for a passing symbolic check.
    detail : str
        What was verified, at which sizes, and any corrections of the paper used.
    seconds : float
        Wall-clock time of the verification.
    """

    name: str
    reference: str
    passed: bool
    residual: float
    kind: str
    detail: str
    seconds: float = 0.0


@dataclass(frozen=True)
class Statement:
    r"""A displayable statement ``lhs relation rhs`` (for the docs).

    Parameters
    ----------
    lhs, rhs : sympy object or str
        Sympy expressions are rendered with :func:`sympy.latex`; strings are raw LaTeX.
    relation : str
        One of ``"="``, ``"⪯"``, ``"⪰"``, ``"≤"``, ``"≥"``, ``"≠"``, ``"⇔"``.
    note : str
        Short explanation shown next to the formula.
    """

    lhs: Any
    relation: str
    rhs: Any
    note: str = ""

    _LATEX_REL = {
        "=": "=",
        "⪯": r"\preceq",
        "⪰": r"\succeq",
        "≤": r"\le",
        "≥": r"\ge",
        "≠": r"\neq",
        "⇔": r"\iff",
        "⇒": r"\Rightarrow",
        "<": "<",
    }

    def latex(self) -> str:
        """Return the statement as a LaTeX string.

        Returns
        -------
        str
            ``latex(lhs) rel latex(rhs)``.
        """

        def tex(obj: Any) -> str:
            return obj if isinstance(obj, str) else sp.latex(obj)

        return f"{tex(self.lhs)} {self._LATEX_REL[self.relation]} {tex(self.rhs)}"


@dataclass(frozen=True)
class Check:
    """One registered derivation check.

    Parameters
    ----------
    name : str
        Identifier, e.g. ``"theorem1_step3_split"``.
    reference : str
        Paper reference: equation, lemma or theorem number and the line of the proof.
    kind : str
        One of :data:`KINDS`.
    summary : str
        One-sentence description of what is proved.
    statement_builder : callable
        ``() -> tuple[Statement, ...]``: the statement in sympy (general-``n`` matrix
        symbols where possible), used for the docs.
    verifier : callable
        ``() -> Verdict``: builds the statement at the test sizes and proves it.
    """

    name: str
    reference: str
    kind: str
    summary: str
    statement_builder: Callable[[], Sequence[Statement]]
    verifier: Callable[[], Verdict]

    def statements(self) -> tuple[Statement, ...]:
        """Build the displayable statements.

        Returns
        -------
        tuple of Statement
        """
        return tuple(self.statement_builder())

    def verify(self) -> CheckResult:
        """Run the verification.

        Returns
        -------
        CheckResult
            An exception inside the verifier is reported as a failure, not raised.
        """
        start = time.perf_counter()
        try:
            verdict = self.verifier()
        except Exception as exc:  # a crashing check is a failing check
            verdict = Verdict(False, math.inf, f"exception: {type(exc).__name__}: {exc}")
        return CheckResult(
            name=self.name,
            reference=self.reference,
            passed=bool(verdict.passed),
            residual=float(verdict.residual),
            kind=self.kind,
            detail=verdict.detail,
            seconds=time.perf_counter() - start,
        )


def _combine(parts: Iterable[tuple[str, Verdict]], header: str = "") -> Verdict:
    """All parts must pass; residual is the largest part residual."""
    parts = list(parts)
    passed = all(v.passed for _, v in parts)
    residual = max((v.residual for _, v in parts), default=0.0)
    lines = [header] if header else []
    for label, v in parts:
        sub = v.detail.splitlines() or [""]
        lines.append(f"[{'ok' if v.passed else 'FAILED'}] {label}: {sub[0]}")
        lines.extend("    " + line for line in sub[1:])
    return Verdict(passed, 0.0 if passed else residual, "\n".join(lines))


def _expect_failure(label: str, verdict: Verdict) -> tuple[str, Verdict]:
    """Turn 'the printed statement is wrong' into a passing part."""
    if verdict.passed:
        return label, Verdict(False, 1.0, "expected the printed form to FAIL, but it holds")
    return label, Verdict(
        True, 0.0, f"printed form fails as expected (residual {verdict.residual:.4g})"
    )


# --------------------------------------------------------------------------------------
# Registry
# --------------------------------------------------------------------------------------

_REGISTRY: list[Check] = []


def _register(
    name: str, reference: str, kind: str, summary: str, statements: Callable[[], Sequence]
) -> Callable[[Callable[[], Verdict]], Callable[[], Verdict]]:
    def deco(fn: Callable[[], Verdict]) -> Callable[[], Verdict]:
        if any(c.name == name for c in _REGISTRY):
            raise ValueError(f"duplicate check name {name}")
        _REGISTRY.append(Check(name, reference, kind, summary, statements, fn))
        return fn

    return deco
