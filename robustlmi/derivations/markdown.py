"""The Markdown page of the registry (``docs/derivations.md``), statements in LaTeX.

``python -m robustlmi.derivations --latex docs/derivations.md`` writes it with
:func:`render_markdown`.
"""

from __future__ import annotations

from collections.abc import Sequence

from .framework import Check
from .registry import CHECKS

__all__ = ["render_markdown"]

_DOC_HEADER = """\
# Symbolic verification of the derivations

`robustlmi.derivations` is a registry of checks that restate every derivation of
Ngo & Godtliebsen, *Data-Driven Robust Control Using Reinforcement Learning*, in sympy and
prove it, together with the corrections of the {doc}`errata page </errata>`. It imports only
sympy, NumPy and the standard library, so it can be audited without the rest of the library.

```text
python -m robustlmi.derivations            # run all checks; last line "N passed, 0 failed"
python -m robustlmi.derivations -v         # also print what each check proved
python -m robustlmi.derivations --only lemma2_identity
python -m robustlmi.derivations --latex docs/derivations.md   # regenerate this page
```

From Python: `CHECKS` (ordered registry), `get_check(name)`, `run_all()` (a list of
`CheckResult(name, reference, passed, residual, kind, detail)`), and the helpers
`verify_equality`, `verify_psd_certificate`, `verify_nonnegative`,
`verify_schur_complement` for statements of your own.

## What counts as verified

* **symbolic-identity**: `lhs - rhs` expands to exactly 0, with generic symbolic matrices
  (every entry a free symbol) at n = 2 and n = 3 (m = 1, 2), and for general n with
  `sympy.MatrixSymbol` algebra wherever that suffices.
* **symbolic-certificate**: `L ⪯ U` is proved by an exact identity
  `U - L = Σ w G Gᵀ + Σ v S` with Gram terms (PSD by construction), weights provably
  non-negative, and hypotheses `S` (e.g. `β²I - ΔPΔPᵀ ⪰ 0`) that other checks prove.
* **symbolic-termwise**: orthant inequalities `xᵀLx ≤ xᵀUx`, proved for every sign
  pattern by writing `x_i = s_i t_i`, `t_i ≥ 0`, and every interval with non-negative slack
  symbols; each monomial of the expanded difference is then provably non-negative.
* **symbolic-schur**: block LMIs are reduced by the congruence `Tᵀ M T = diag(Schur, W)`
  with a unit lower-triangular `T`.
* **numeric-randomized**: seeded random sampling, used only for the Perron–Frobenius step
  of `β = ‖D‖₂`.
* **erratum**: passes when the printed statement is shown wrong *and* the corrected one
  right.

Equation numbers count the numbered displays of `paper/robust-rl-lmi.tex` in order; the
LaTeX label follows in brackets. "Erratum Ek" is entry Ek of the {doc}`errata page </errata>`.

## Findings of the verification

The errata page records them too: in E10 and under *Corrections found while verifying the
proofs*.

* Lemma 3's printed middle step `Σ|a_ij x_i x_j| = Σ c_ij x_i x_j` is false; the lemma
  holds by the termwise argument (`erratum_lemma3_middle_step`).
* The frequent-mode bound `ΔPΔPᵀ ≤ ΔP_max ΔP_maxᵀ` holds only along `x` in its orthant,
  not in the PSD order (`orthant_bound_is_local`), and at a state with a zero entry
  Definition 1's tie rule (`x_i x_j = 0 → max`) can break it; evaluate `maximize` at the
  sign vector `s` with `sign(0) = +1` (`orthant_bound_tie_rule`).
* Theorem 2's printed final bound omits `H_i` and the `αI` of Eq. (47); both are restored
  (they are present in Eqs. (29)-(30)).
"""


def render_markdown(checks: Sequence[Check] | None = None) -> str:
    """Render the registry as a Markdown page with LaTeX statements.

    Parameters
    ----------
    checks : sequence of Check, optional
        Defaults to :data:`CHECKS`.

    Returns
    -------
    str
        The page: explanation, a table of the checks, then each statement in ``$$``. Every
        registered statement renders; a hand-built check whose statements
        :func:`sympy.latex` cannot print raises what sympy raises.

    Examples
    --------
    >>> from robustlmi.derivations import get_check
    >>> render_markdown([get_check("lemma2_identity")]).startswith("# Symbolic verification")
    True
    """
    checks = CHECKS if checks is None else checks
    out = [_DOC_HEADER, "## Checks\n", "| # | name | kind | paper reference |", "|---|---|---|---|"]
    for i, c in enumerate(checks, 1):
        ref = c.reference.replace("|", "\\|")
        out.append(f"| {i} | `{c.name}` | {c.kind} | {ref} |")
    out.append("")
    for i, c in enumerate(checks, 1):
        out.append(f"### {i}. `{c.name}`\n")
        out.append(f"*Reference:* {c.reference}  ")
        out.append(f"*Kind:* {c.kind}\n")
        out.append(c.summary + "\n")
        for st in c.statements():
            out.append(f"$$ {st.latex()} $$\n")
            if st.note:
                out.append(f"({st.note})\n")
    return "\n".join(out)
