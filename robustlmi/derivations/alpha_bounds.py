"""Checks of the optional tighter bounds on ``αΔP`` (erratum E13, the ``alpha_bound`` option).

* ``alpha_bound_general_tight``: the alternatives to Eq. (42) and ``H`` of Eq. (24);
* ``alpha_bound_frequent_tight``: the alternative to Eq. (47) via Lemma 3.
"""

from __future__ import annotations

import sympy as sp

from .framework import KIND_CERTIFICATE, Statement, Verdict, _combine, _register
from .lemma3 import _orthant_data
from .lines import theorem1_lines
from .problem import _G, SymbolicProblem, _frequent_symbols, _scalar, _size_label
from .theorem1 import _BETA_REASON, _beta_gap, _general_and_explicit
from .theorem2 import _t2_problems
from .verify import verify_nonnegative, verify_psd_certificate

__all__: list[str] = []


def _st_alpha_gen() -> tuple[Statement, ...]:
    g = _G()
    dP, I, a, b = g.dP, g.I, g.alpha, g.beta
    return (
        Statement(
            a * dP,
            "⪯",
            a * (dP * dP.T / 2 + I / 2),
            r"certificate $\frac{\alpha}{2}(\Delta P - I)(\Delta P - I)^T$",
        ),
        Statement(a * (dP * dP.T / 2 + I / 2), "⪯", a * (b**2 + 1) / 2 * I),
        Statement(
            a * (dP * dP.T / 2 + I / 2),
            "⪯",
            a * (dP * dP.T / 2 + I),
            "the option is never looser than the paper's bound",
        ),
    )


@_register(
    "alpha_bound_general_tight",
    "Erratum E13 (faithful by default, better by option: the alpha_bound option); "
    "alternative to Eq. (42) and H of Eq. (24)",
    KIND_CERTIFICATE,
    "αΔP ⪯ α(½ΔPΔP^T + ½I) ⪯ α(β²+1)/2 I, and α(½ΔPΔP^T + ½I) ⪯ α(½ΔPΔP^T + I), so the "
    "tighter H = P̂ + (β²/2 + ½)I never yields a smaller α.",
    _st_alpha_gen,
)
def _v_alpha_gen() -> Verdict:
    def one(pb: SymbolicProblem) -> Verdict:
        dP, I, a, b = pb.dP, pb.I, pb.alpha, pb.beta
        tight = a * (dP * dP.T / 2 + I / 2)
        return _combine(
            [
                (
                    "αΔP ⪯ tight",
                    verify_psd_certificate(
                        a * dP, tight, gram=[(a / 2, dP - I)], symmetric=pb.symmetric
                    ),
                ),
                (
                    "tight ⪯ α(β²+1)/2 I",
                    verify_psd_certificate(
                        tight,
                        a * (b**2 + 1) / 2 * I,
                        assumed=[(a / 2, _beta_gap(pb), _BETA_REASON)],
                        symmetric=pb.symmetric,
                    ),
                ),
                (
                    "tight ⪯ paper's α(½ΔPΔP^T + I)",
                    verify_psd_certificate(
                        tight,
                        theorem1_lines(pb)["alpha_mid"],
                        gram=[(a / 2, I)],
                        symmetric=pb.symmetric,
                    ),
                ),
            ]
        )

    return _general_and_explicit(one)


def _st_alpha_freq() -> tuple[Statement, ...]:
    g = _G()
    C, _ = _frequent_symbols(g)
    I = g.I
    return (
        Statement(g.x.T * g.dP * g.x, "≤", g.x.T * C * g.x, "Lemma 3"),
        Statement((C * C.T + I) / 2 - C, "=", (C - I) * (C - I).T / 2, r"$C = C^T$"),
        Statement((C * C.T + I) / 2, "⪯", C * C.T / 2 + I),
    )


@_register(
    "alpha_bound_frequent_tight",
    "Erratum E13 (faithful by default, better by option); alternative to Eq. (47) via Lemma 3",
    KIND_CERTIFICATE,
    "On the orthant x^TΔPx <= x^TCx (Lemma 3, termwise, n = 2, 3) and ½(CC^T + I) - C = "
    "½(C - I)(C - I)^T ⪰ 0 for symmetric C, so αΔP ≤ α·½(CC^T + I) ⪯ α(½CC^T + I) along x.",
    _st_alpha_freq,
)
def _v_alpha_freq() -> Verdict:
    parts = []
    for pb, C, _H, sym in _t2_problems():
        I = pb.I
        parts.append(
            (
                f"{_size_label(pb)}: ½(CC^T+I) - C",
                verify_psd_certificate(
                    C, (C * C.T + I) / 2, gram=[(sp.Rational(1, 2), C - I)], symmetric=sym
                ),
            )
        )
        parts.append(
            (
                f"{_size_label(pb)}: ½(CC^T+I) ⪯ ½CC^T + I",
                verify_psd_certificate(
                    (C * C.T + I) / 2, C * C.T / 2 + I, gram=[(sp.Rational(1, 2), I)], symmetric=sym
                ),
            )
        )
    for n in (2, 3):
        bad = []
        for s, x, dP, _D, C, _t in _orthant_data(n):
            if not verify_nonnegative(_scalar(x.T * C * x - x.T * dP * x)).passed:
                bad.append(s)
        parts.append(
            (
                f"n={n}: x^TΔPx <= x^TCx on every orthant",
                Verdict(not bad, float(len(bad)), f"{2**n} orthants" if not bad else str(bad)),
            )
        )
    return _combine(parts)
