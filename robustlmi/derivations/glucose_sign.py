"""Check of the sign of the glucose study's initial policy (erratum E11).

``erratum11_glucose_policy_sign``: Eq. (55) against the model of Eqs. (51)-(52) and Table 1.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import sympy as sp

from .framework import KIND_ERRATUM, Statement, Verdict, _combine, _register
from .verify import verify_equality

__all__: list[str] = []


def _glucose() -> dict[str, Any]:
    p1, p2, p3 = sp.Rational(1, 5), sp.Rational(28, 1000), sp.Rational(1, 10000)
    Vp = sp.Integer(2730)
    g_target = sp.Integer(5)  # 90 mg/dL = 5.0 mmol/L (18 mg/dL per mmol/L)
    g, chi, u = sp.symbols("g chi u", real=True)
    f = sp.Matrix([-p1 * g - chi * (g + g_target), -p2 * chi + p3 * Vp * u])
    at = {g: 0, chi: 0, u: 0}
    A = f.jacobian([g, chi]).xreplace(at)
    B = f.jacobian([u]).xreplace(at)
    return {"p1": p1, "p2": p2, "p3": p3, "V": Vp, "gt": g_target, "A": A, "B": B}


def _st_glucose() -> tuple[Statement, ...]:
    d = _glucose()
    return (
        Statement(sp.Symbol("A"), "=", d["A"], "linearisation at g = 0 (deviation), χ = 0"),
        Statement(sp.Symbol("B"), "=", d["B"]),
        Statement(
            r"K_0 = [0.27,\ -266]", "⇒", r"\text{unstable}", r"printed $u = -0.27g + 266\chi$"
        ),
        Statement(
            r"K_0 = [-0.27,\ 266]", "⇒", r"\text{stable (Routh–Hurwitz)}", r"$u = 0.27g - 266\chi$"
        ),
    )


@_register(
    "erratum11_glucose_policy_sign",
    "Erratum E11; Eq. (55) (initial policy u = -K_0x = -0.27g + 266χ); glucose model Eqs. "
    "(51)-(52) and Table 1",
    KIND_ERRATUM,
    "Routh–Hurwitz on the 2x2 closed loop of the linearised glucose model: the printed reading "
    "K0 = [0.27, -266] is unstable, K0 = [-0.27, 266] (u = 0.27g - 266χ) is stable.",
    _st_glucose,
)
def _v_glucose() -> Verdict:
    d = _glucose()
    A, B = d["A"], d["B"]
    p1, p2, gt = d["p1"], d["p2"], d["gt"]
    b = d["p3"] * d["V"]
    parts = [
        (
            "Jacobian A = [[-p1, -g_target], [0, -p2]]",
            verify_equality(A, sp.Matrix([[-p1, -gt], [0, -p2]])),
        ),
        ("Jacobian B = [0; p3 V]", verify_equality(B, sp.Matrix([[0], [b]]))),
    ]
    s, k1, k2 = sp.symbols("s k_1 k_2", real=True)
    cp = (s * sp.eye(2) - (A - B * sp.Matrix([[k1, k2]]))).det()
    a1 = p1 + p2 + b * k2
    a0 = p1 * (p2 + b * k2) - gt * b * k1
    parts.append(("det(sI - (A - BK)) = s² + a1 s + a0", verify_equality(cp, s**2 + a1 * s + a0)))
    info = []
    for label, K, want_stable in (
        ("printed K0 = [0.27, -266]", (sp.Rational(27, 100), -266), False),
        ("corrected K0 = [-0.27, 266]", (sp.Rational(-27, 100), 266), True),
    ):
        rep = {k1: K[0], k2: K[1]}
        c1, c0 = a1.xreplace(rep), a0.xreplace(rep)
        stable = bool(c1 > 0 and c0 > 0)  # Routh–Hurwitz for a monic quadratic
        Acl = np.array((A - B * sp.Matrix([list(K)])).tolist(), dtype=float)
        eig = np.linalg.eigvals(Acl)
        ok = stable == want_stable
        info.append(
            f"{label}: a1 = {float(c1):.4g}, a0 = {float(c0):.4g}, "
            f"poles {np.round(np.sort(eig.real), 4).tolist()}"
        )
        parts.append(
            (
                f"{label} is {'stable' if want_stable else 'unstable'}",
                Verdict(ok, 0.0 if ok else 1.0, info[-1]),
            )
        )
    return _combine(
        parts,
        (
            "x = [g, χ]: g = plasma glucose minus the 90 mg/dL = 5.0 mmol/L target, in mmol/L; "
            "χ = interstitial insulin activity, 1/min; u = i - i_b, μIU/mL; t in min. Model "
            "dg/dt = -p1 g - χ (g + g_target), dχ/dt = -p2 χ + p3 V u (meal and noise terms "
            "omitted), p1 = 0.2, p2 = 0.028, p3 = 1e-4, V = 2730 (Table 1), linearised at "
            "g = 0, χ = 0, u = 0."
        ),
    )
