"""Tests of :mod:`robustlmi.derivations`.

Every registered derivation check of the paper (Ngo & Godtliebsen) must pass, and the
checker itself must reject wrong statements: a flipped sign in a Theorem 1 line, the printed
third block of Eq. (20), a wrong Lemma 2 certificate, and so on.
"""

from __future__ import annotations

import ast
import dataclasses
import re
import subprocess
import sys
from pathlib import Path

import pytest
import sympy as sp

from robustlmi import derivations as dv
from robustlmi.derivations import cli, registry

ROOT = Path(__file__).resolve().parents[1]
NAMES = [c.name for c in dv.CHECKS]


# --------------------------------------------------------------------------------------
# The registry
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_check_passes(name):
    result = dv.get_check(name).verify()
    assert result.passed, f"{name} failed:\n{result.detail}"
    assert result.residual == 0.0
    assert result.name == name
    assert result.kind in dv.KINDS
    assert result.reference


def test_registry_size_and_unique_names():
    assert len(dv.CHECKS) >= 20
    assert len(set(NAMES)) == len(NAMES)


def test_registry_covers_the_required_checks():
    required = {
        "lemma1_lyapunov_derivative",
        "lemma1_bellman_exact",
        "lemma2_identity",
        "lemma2_scaled_young",
        "lemma3_termwise",
        "orthant_dPdPT_bound",
        "beta_quadratic_form_bound",
        "beta_norm_exact",
        "theorem1_step1_product_rule",
        "theorem1_step2_closed_loop",
        "theorem1_step3_split",
        "theorem1_step4_lyapunov",
        "theorem1_step5_expand",
        "theorem1_bound_prev_K",
        "theorem1_bound_next_K",
        "theorem1_bound_alpha",
        "theorem1_final_sum",
        "theorem1_lmi_schur",
        "gain_bound_schur",
        "theorem2_equalities",
        "theorem2_bound_Hi",
        "theorem2_bound_next_K",
        "theorem2_bound_alpha",
        "theorem2_final_sum",
        "theorem2_lmi_schur",
        "alpha_bound_general_tight",
        "alpha_bound_frequent_tight",
        "completing_square",
        "erratum5_general_lmi_third_block",
        "erratum1_least_squares",
        "erratum1_kronecker_basis",
        "erratum6_gain_bound_block",
        "erratum11_glucose_policy_sign",
        "erratum3_cost_includes_control",
    }
    assert required <= set(NAMES)
    used = {c.kind for c in dv.CHECKS}
    assert used == set(dv.KINDS)
    # the only randomized numerical check is the Perron–Frobenius step, labelled as such
    numeric = [c.name for c in dv.CHECKS if c.kind == dv.KIND_NUMERIC]
    assert numeric == ["beta_norm_exact"]


@pytest.mark.parametrize("name", NAMES)
def test_statements_render_to_latex(name):
    statements = dv.get_check(name).statements()
    assert statements
    for st in statements:
        text = st.latex()
        assert isinstance(text, str) and text.strip()


def test_get_check_unknown_name():
    with pytest.raises(KeyError):
        dv.get_check("no_such_check")


def test_run_all_subset_in_order():
    results = dv.run_all(["lemma2_identity", "gain_bound_schur"])
    assert [r.name for r in results] == ["lemma2_identity", "gain_bound_schur"]
    assert all(isinstance(r, dv.CheckResult) and r.passed for r in results)


PACKAGE = ROOT / "robustlmi" / "derivations"


@pytest.mark.parametrize("path", sorted(PACKAGE.glob("*.py")), ids=lambda p: p.name)
def test_module_imports_only_stdlib_numpy_sympy(path):
    """Each module imports only the standard library, NumPy, SymPy and its own package."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    roots = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            roots |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: only within robustlmi.derivations
                assert node.level == 1, f"{path.name}: import from outside the package"
                continue
            roots.add(node.module.split(".")[0])
    third_party = roots - set(sys.stdlib_module_names)
    assert third_party <= {"numpy", "sympy"}, third_party


def test_registry_order_follows_the_sections():
    """CHECKS lists the checks section by section, each section's checks in module order."""
    modules = [c.verifier.__module__ for c in dv.CHECKS]
    sections = [f"robustlmi.derivations.{name}" for name in registry.SECTIONS]
    assert sorted(set(modules), key=sections.index) == sections
    assert modules == sorted(modules, key=sections.index)
    assert dv.CHECKS[0].name == "lemma1_lyapunov_derivative"
    assert dv.CHECKS[-1].name == "direct_change_of_variables"


# --------------------------------------------------------------------------------------
# The checker rejects wrong statements
# --------------------------------------------------------------------------------------

PROBLEMS = [dv.symbolic_problem(), dv.symbolic_problem(2, 1), dv.symbolic_problem(3, 2)]
PROBLEM_IDS = ["general-n", "n2m1", "n3m2"]


@pytest.mark.parametrize("pb", PROBLEMS, ids=PROBLEM_IDS)
def test_theorem1_line_with_flipped_sign_fails(pb):
    L = dv.theorem1_lines(pb)
    assert dv.verify_equality(L["line5"], L["line6"], symmetric=pb.symmetric).passed
    # flip the sign of -ΔP B K_{i+1} in line 6
    wrong = L["line6"] + 2 * pb.dP * pb.B * pb.K_next
    verdict = dv.verify_equality(L["line5"], wrong, symmetric=pb.symmetric)
    assert not verdict.passed
    assert verdict.residual > 0


@pytest.mark.parametrize("pb", PROBLEMS, ids=PROBLEM_IDS)
def test_split_with_alpha_twice_fails(pb):
    L = dv.theorem1_lines(pb)
    verdict = dv.verify_equality(L["line3"], L["line4_printed"], symmetric=pb.symmetric)
    assert not verdict.passed


@pytest.mark.parametrize("n, m", [(2, 1), (3, 2)])
def test_printed_beta4_block_is_not_theorem1(n, m):
    pb = dv.symbolic_problem(n, m)
    final = dv.theorem1_lines(pb)["final"]
    printed = dv._general_block(pb, -pb.gamma1 / pb.beta**2 * pb.I)
    corrected = dv._general_block(pb, -pb.gamma1 * pb.I)
    assert not dv.verify_schur_complement(printed, n, final).passed
    assert dv.verify_schur_complement(corrected, n, final).passed
    # what the printed block does give
    beta4 = final + (pb.beta**4 - pb.beta**2) / pb.gamma1 * pb.I
    assert dv.verify_schur_complement(printed, n, beta4).passed


def test_printed_beta4_block_general_n():
    g = dv.symbolic_problem()
    final = dv.theorem1_lines(g)["final"]
    rows = dv._general_block_rows(g, -g.gamma1 / g.beta**2 * g.I)
    assert not dv.verify_schur_complement(rows, 1, final, symmetric=g.symmetric).passed


def test_schur_requires_definite_w():
    pb = dv.symbolic_problem(2, 1)
    K = pb.K_next
    # [[ζI, K^T], [K, -I]] with the claimed "ζI - K^T K": W = -I is not positive definite
    blk = dv._blocks([[pb.zeta * pb.I, K.T], [K, -sp.eye(1)]])
    assert not dv.verify_schur_complement(
        blk, 2, pb.zeta * pb.I - K.T * K, definite="positive"
    ).passed


def test_schur_rejects_non_symmetric_block():
    z = sp.Symbol("z", positive=True)
    blk = sp.Matrix([[z, 1], [2, -1]])
    assert not dv.verify_schur_complement(blk, 1, sp.Matrix([[z + 2]])).passed


@pytest.mark.parametrize("shape", [(2, 2), (3, 2)])
def test_wrong_lemma2_certificate_fails(shape):
    E = dv.symbolic_matrix("e", *shape)
    F = dv.symbolic_matrix("f", *shape)
    lower, upper = E * F.T + F * E.T, E * E.T + F * F.T
    assert dv.verify_psd_certificate(lower, upper, gram=[(1, E - F)]).passed
    assert not dv.verify_psd_certificate(lower, upper, gram=[(1, E + F)]).passed
    # the reversed inequality has no certificate of this form
    assert not dv.verify_psd_certificate(upper, lower, gram=[(1, E - F)]).passed


def test_negative_weight_is_rejected():
    pb = dv.symbolic_problem(2, 1)
    L = dv.theorem1_lines(pb)
    a = pb.alpha
    good = [(a / 2, pb.dP - pb.I), (a / 2, pb.I)]
    assert dv.verify_psd_certificate(L["alpha"], L["alpha_mid"], gram=good).passed
    bad = [(-a / 2, pb.dP - pb.I), (3 * a / 2, pb.I)]
    verdict = dv.verify_psd_certificate(L["alpha"], L["alpha_mid"], gram=bad)
    assert not verdict.passed
    assert "not provably >= 0" in verdict.detail


def test_verify_nonnegative():
    t1, t2 = sp.symbols("t1 t2", nonnegative=True)
    x, y = sp.symbols("x y", real=True)
    assert dv.verify_nonnegative((t1 + 2 * t2) ** 2 + t1 * t2).passed
    assert dv.verify_nonnegative(x**2 + y**2).passed
    verdict = dv.verify_nonnegative(x * y)
    assert not verdict.passed and verdict.residual == 1.0
    # a true inequality that is not termwise provable is reported as not proved
    assert not dv.verify_nonnegative((x - y) ** 2).passed


def test_verify_equality_is_exact():
    x = sp.Symbol("x", real=True)
    identity = sp.sin(x) ** 2 + sp.cos(x) ** 2
    assert not dv.verify_equality(identity, 1).passed  # expand alone does not prove it
    assert dv.verify_equality(identity, 1, method="simplify").passed
    assert not dv.verify_equality(sp.Matrix([[x, 0]]), sp.Matrix([[x], [0]])).passed
    n = sp.Symbol("n", integer=True, positive=True)
    P = sp.MatrixSymbol("P", n, n)
    # P^T = P only when declared symmetric
    assert not dv.verify_equality(P.T, P).passed
    assert dv.verify_equality(P.T, P, symmetric=(P,)).passed


def test_user_defined_check_from_wrong_statement():
    pb = dv.symbolic_problem(2, 1)
    L = dv.theorem1_lines(pb)

    def verifier():
        return dv.verify_equality(L["line4"], L["line5"] - pb.alpha * pb.dP)

    check = dv.Check(
        name="wrong_line5",
        reference="Theorem 1 proof line 5 with αΔP dropped",
        kind=dv.KIND_IDENTITY,
        summary="deliberately wrong",
        statement_builder=lambda: (dv.Statement(L["line4"], "=", L["line5"]),),
        verifier=verifier,
    )
    result = check.verify()
    assert not result.passed
    assert result.residual > 0


def test_crashing_verifier_is_a_failure():
    def verifier():
        raise RuntimeError("boom")

    check = dv.Check("crash", "none", dv.KIND_IDENTITY, "", lambda: (), verifier)
    result = check.verify()
    assert not result.passed
    assert "boom" in result.detail


def test_maximize_symbolic_definition1():
    lower = sp.Matrix([[-1, -2], [-3, -4]])
    upper = sp.Matrix([[1, 2], [3, 4]])
    assert dv.maximize_symbolic(lower, upper, (1, -1)) == sp.Matrix([[1, -2], [-3, 4]])
    # Definition 1 reads x_i x_j = 0 as ">= 0", i.e. the upper end point
    assert dv.maximize_symbolic(lower, upper, (0, -1)) == sp.Matrix([[1, 2], [3, 4]])
    with pytest.raises(ValueError):
        dv.maximize_symbolic(lower, upper, sp.symbols("a b", real=True))


# --------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------


def _stub_checks(passed=True):
    """Every registered check with its verifier replaced by a constant verdict.

    The command line's formatting is tested on these, so that every check runs once in the
    test suite (``test_check_passes``), not again through the command line.
    """
    verdict = dv.Verdict(passed, 0.0 if passed else 1.0, "stub verdict\nsecond line")
    return tuple(dataclasses.replace(c, verifier=lambda: verdict) for c in dv.CHECKS)


def test_cli_lists_every_check_in_order(monkeypatch, capsys):
    monkeypatch.setattr(cli, "CHECKS", _stub_checks())
    assert dv.main([]) == 0
    out = capsys.readouterr().out
    lines = out.strip().splitlines()
    assert lines[-1] == f"{len(dv.CHECKS)} passed, 0 failed"
    assert lines[-2].startswith("Total time:")
    status = [line.split()[1] for line in lines if line.startswith("PASS")]
    assert status == NAMES
    references = [line.strip() for line in lines if line.startswith("      ") and
                  not line.startswith("        ")]
    assert references == [c.reference for c in dv.CHECKS]
    assert "stub verdict" not in out  # details only with -v or on failure
    monkeypatch.setattr(cli, "CHECKS", _stub_checks()[:2])
    assert dv.main(["-v"]) == 0
    verbose = capsys.readouterr().out
    assert verbose.count("        stub verdict") == 2 and "        second line" in verbose


def test_cli_runs_in_a_subprocess():
    """``python -m robustlmi.derivations`` works as a script (on two cheap checks)."""
    proc = subprocess.run(
        [sys.executable, "-m", "robustlmi.derivations", "--only", "lemma2_identity",
         "--only", "gain_bound_schur"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stderr == ""
    lines = proc.stdout.strip().splitlines()
    assert re.match(r"^PASS\s+lemma2_identity\s+symbolic-certificate\s+[\d.]+ s  residual 0$",
                    lines[0]), lines[0]
    assert re.match(r"^PASS\s+gain_bound_schur\s", lines[2]), lines[2]
    assert lines[-2].startswith("Total time:")
    assert lines[-1] == "2 passed, 0 failed"


def test_cli_list(capsys):
    assert dv.main(["--list"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert [line.split()[0] for line in lines] == NAMES


def test_cli_only(monkeypatch, capsys):
    stubs = _stub_checks()
    monkeypatch.setattr(cli, "CHECKS", stubs)
    monkeypatch.setattr(registry, "CHECKS", stubs)
    assert dv.main(["--only", "lemma3_termwise,lemma2_identity", "--only", "beta_norm_exact"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert out[-1] == "3 passed, 0 failed"
    # in the order asked for
    ran = [line.split()[1] for line in out if line.startswith("PASS")]
    assert ran == ["lemma3_termwise", "lemma2_identity", "beta_norm_exact"]


def test_cli_unknown_name(capsys):
    assert dv.main(["--only", "no_such_check"]) == 2
    assert "no_such_check" in capsys.readouterr().err


def test_cli_latex(tmp_path):
    path = tmp_path / "derivations.md"
    assert dv.main(["--latex", str(path)]) == 0
    text = path.read_text(encoding="utf-8")
    for name in NAMES:
        assert f"`{name}`" in text
    assert "$$" in text and r"\preceq" in text


def test_cli_reports_failure(monkeypatch, capsys):
    failing = dv.Check(
        "always_fails",
        "none",
        dv.KIND_IDENTITY,
        "",
        lambda: (),
        lambda: dv.Verdict(False, 1.0, "forced"),
    )
    monkeypatch.setattr(cli, "CHECKS", (failing,))
    assert dv.main([]) == 1
    out = capsys.readouterr().out.strip().splitlines()
    assert out[-1] == "0 passed, 1 failed"
    assert "        forced" in out  # a failing check prints its detail without -v
    monkeypatch.setattr(cli, "CHECKS", _stub_checks(passed=False)[:3])
    assert dv.main([]) == 1
    out = capsys.readouterr().out.strip().splitlines()
    assert out[-1] == "0 passed, 3 failed"
    assert sum(line.startswith("FAIL") for line in out) == 3
