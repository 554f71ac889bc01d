"""Checks of Lemma 2, Eq. (36) (``EF^T + FE^T ⪯ EE^T + FF^T``), and its scaled form.

* ``lemma2_identity``: Eq. (36) and its proof, Eqs. (37)-(39);
* ``lemma2_scaled_young``: the γ-weighted form used in Eqs. (40)-(41) and (46).
"""

from __future__ import annotations

from typing import Any

import sympy as sp

from .framework import KIND_CERTIFICATE, Statement, Verdict, _combine, _register
from .problem import symbolic_matrix
from .verify import verify_equality, verify_psd_certificate

__all__: list[str] = []


def _lemma2_mats() -> list[tuple[str, Any, Any]]:
    nn = sp.Symbol("n", integer=True, positive=True)
    p = sp.Symbol("p", integer=True, positive=True)
    out = [("general n x p", sp.MatrixSymbol("E", nn, p), sp.MatrixSymbol("F", nn, p))]
    for r, c in ((2, 2), (3, 2)):
        out.append((f"{r}x{c}", symbolic_matrix("e", r, c), symbolic_matrix("f", r, c)))
    return out


def _st_lemma2() -> tuple[Statement, ...]:
    _, E, F = _lemma2_mats()[0]
    return (
        Statement((E - F) * (E - F).T, "=", E * E.T + F * F.T - E * F.T - F * E.T, "Eq. (38)"),
        Statement(
            E * F.T + F * E.T,
            "⪯",
            E * E.T + F * F.T,
            r"Eq. (36); certificate $(E-F)(E-F)^T \succeq 0$",
        ),
    )


@_register(
    "lemma2_identity",
    "Lemma 2, Eq. (36) [lemma_matrix_product] and its proof Eqs. (37)-(39)",
    KIND_CERTIFICATE,
    "E F^T + F E^T ⪯ E E^T + F F^T, with certificate (E - F)(E - F)^T (a Gram form).",
    _st_lemma2,
)
def _v_lemma2_identity() -> Verdict:
    parts = []
    for label, E, F in _lemma2_mats():
        parts.append(
            (
                f"{label}: Eq. (38) expansion",
                verify_equality((E - F) * (E - F).T, E * E.T + F * F.T - E * F.T - F * E.T),
            )
        )
        parts.append(
            (
                f"{label}: Eq. (36) certificate",
                verify_psd_certificate(E * F.T + F * E.T, E * E.T + F * F.T, gram=[(1, E - F)]),
            )
        )
    return _combine(parts)


def _st_lemma2_scaled() -> tuple[Statement, ...]:
    _, E, F = _lemma2_mats()[0]
    g = sp.Symbol("gamma", positive=True)
    G = sp.sqrt(g) * E - F / sp.sqrt(g)
    return (
        Statement(
            E * F.T + F * E.T,
            "⪯",
            g * E * E.T + F * F.T / g,
            r"certificate $(\sqrt\gamma E - F/\sqrt\gamma)(\cdot)^T$",
        ),
        Statement(g * E * E.T + F * F.T / g - E * F.T - F * E.T, "=", G * G.T),
    )


@_register(
    "lemma2_scaled_young",
    "Lemma 2 in the scaled form used by Theorem 1, Eqs. (40)-(41), and Theorem 2, Eq. (46) "
    "(the paper cites Lemma 2 but uses this gamma-weighted version)",
    KIND_CERTIFICATE,
    "E F^T + F E^T ⪯ γ E E^T + (1/γ) F F^T for γ > 0, certificate (√γ E - F/√γ)(√γ E - F/√γ)^T.",
    _st_lemma2_scaled,
)
def _v_lemma2_scaled() -> Verdict:
    g = sp.Symbol("gamma", positive=True)
    parts = []
    for label, E, F in _lemma2_mats():
        parts.append(
            (
                label,
                verify_psd_certificate(
                    E * F.T + F * E.T,
                    g * E * E.T + F * F.T / g,
                    gram=[(1, sp.sqrt(g) * E - F / sp.sqrt(g))],
                ),
            )
        )
    return _combine(parts)
