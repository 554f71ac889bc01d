"""The symbolic LMIs of the derivation registry are the matrices :mod:`robustlmi.lmi` assembles.

:mod:`robustlmi.derivations` proves, in sympy, that the LMIs of Theorem 1 (Eq. (20) as
corrected by erratum E5, with ``U, M, H`` of Eqs. (22)-(24)), of Theorem 2 (Eq. (27) with
``V, M`` of Eqs. (29)-(30)) and the gain bound (Eqs. (21), (28) as corrected by erratum E6)
imply the decrease of the value function. :class:`robustlmi.lmi.PolicyLMI` assembles the same
LMIs numerically for the solvers. Nothing in either module refers to the other; this test
links them: for random numbers, the registry's sympy matrices
(:func:`~robustlmi.derivations.theorem1_lmi`, :func:`~robustlmi.derivations.theorem2_lmi`,
:func:`~robustlmi.derivations.gain_bound_lmi`), lambdified, equal what ``PolicyLMI`` assembles
from the same numbers (``stability_matrices``, its ``affine_form`` and ``gain_matrix``), to
rounding, for several sizes ``(n, m)`` and random draws.

In frequent mode ``C = maximize(ΔP, x)`` is also computed on the symbolic side, with the
registry's :func:`~robustlmi.derivations.maximize_symbolic` (Definition 1) on a symbolic radius
``D``; ``H_i`` is taken from ``PolicyLMI`` (Theorem 2 holds for any ``H_i`` satisfying Eq. (45);
the registry proves Eq. (45) for ``H_i = maximize([-E, E], x)``, ``E = D|G| + |G|^T D``, and
``PolicyLMI`` uses the exact, entrywise smaller radius), and checked against that bound along
``x``.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
import sympy as sp

from robustlmi import derivations as dv
from robustlmi.lmi import PolicyLMI

SIZES = [(1, 1), (2, 1), (3, 2), (4, 2)]
DRAWS = 5


def _close(actual: np.ndarray, expected: np.ndarray) -> bool:
    """Equal to rounding: ``rtol = atol = 1e-12``, ``atol`` relative to the largest entry."""
    scale = max(1.0, float(np.max(np.abs(expected))))
    return actual.shape == expected.shape and np.allclose(
        actual, expected, rtol=1e-12, atol=1e-12 * scale
    )


def _bind(binding: dict, symbolic, numeric) -> None:
    """Map every entry symbol of ``symbolic`` to the entry of ``numeric`` at its position."""
    symbolic = sp.Matrix(symbolic)
    numeric = np.atleast_2d(np.asarray(numeric, dtype=float))
    assert symbolic.shape == numeric.shape
    for (i, j), value in np.ndenumerate(numeric):
        entry = symbolic[i, j]
        if entry.is_Symbol:
            previous = binding.setdefault(entry, float(value))
            assert previous == float(value), f"{entry} is bound twice (not symmetric?)"


@functools.cache
def _lambdified(n: int, m: int, mode: str):
    """``(problem, symbols, f_stability, f_gain, C, H)`` with ``f(*values)`` the LMI matrices."""
    pb = dv.symbolic_problem(n, m)
    if mode == "general":
        C = H = None
        stability = dv.theorem1_lmi(pb)
    else:
        C = dv.symbolic_matrix("c", n, n, symmetric=True)
        H = dv.symbolic_matrix("h", n, n, symmetric=True)
        stability = dv.theorem2_lmi(pb, C, H)
    gain = dv.gain_bound_lmi(pb)
    symbols = sorted(stability.free_symbols | gain.free_symbols, key=str)
    return (
        pb,
        symbols,
        sp.lambdify(symbols, stability, "numpy"),
        sp.lambdify(symbols, gain, "numpy"),
        C,
        H,
    )


def _draw(rng: np.random.Generator, n: int, m: int) -> dict:
    """Random data of one policy update (symmetric ``P_hat, Q, R``, non-negative ``D``)."""

    def spd(k):
        F = rng.normal(size=(k, k))
        return F @ F.T + 0.5 * np.eye(k)

    D = np.abs(rng.normal(scale=0.3, size=(n, n)))
    return {
        "B": rng.normal(size=(n, m)),
        "K_current": rng.normal(size=(m, n)),
        "K_next": rng.normal(size=(m, n)),
        "P_hat": spd(n),
        "D": D + D.T,
        "Q": spd(n),
        "R": spd(m),
        "x": rng.normal(size=n),
        "alpha": rng.uniform(0.05, 2.0),
        "gamma1": rng.uniform(0.1, 3.0),
        "gamma2": rng.uniform(0.1, 3.0),
        "gain_bound": rng.uniform(0.5, 3.0),
    }


def _policy_lmi(data: dict, mode: str, **options) -> PolicyLMI:
    return PolicyLMI(
        B=data["B"],
        K_current=data["K_current"],
        P_hat=data["P_hat"],
        D=data["D"],
        Q=data["Q"],
        R=data["R"],
        mode=mode,
        gain_bound=data["gain_bound"],
        x=data["x"] if mode == "frequent" else None,
        **options,
    )


def _symbolic_values(data: dict, lmi: PolicyLMI, mode: str) -> tuple[list, dict]:
    """The lambdified matrices' arguments for ``data``, and the binding used."""
    pb, symbols, _, _, C, H = _lambdified(lmi.n, lmi.m, mode)
    binding: dict = {}
    for name in ("B", "K_current", "P_hat", "Q", "R"):
        attr = "K_i" if name == "K_current" else name
        _bind(binding, getattr(pb, attr), data[name])
    _bind(binding, pb.K_next, data["K_next"])
    binding[pb.alpha] = data["alpha"]
    binding[pb.gamma1] = data["gamma1"]
    binding[pb.gamma2] = data["gamma2"]
    binding[pb.zeta] = data["gain_bound"] ** 2
    if mode == "general":
        binding[pb.beta] = lmi.beta
    else:
        _bind(binding, C, lmi.C)
        _bind(binding, H, lmi.H_i)
    return [binding[s] for s in symbols], binding


def _numeric(lmi: PolicyLMI, data: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``PolicyLMI``'s stability and gain matrices at ``z``, and ``F(z)`` from its affine form."""
    z = lmi.pack(data["K_next"], data["alpha"], data["gamma1"], data["gamma2"])
    (F,) = lmi.stability_matrices(z)
    G = lmi.gain_matrix(lmi.unpack(z)[0])
    F0, F_coefficients, _, _ = lmi.affine_form()
    return F, G, F0[0] + np.tensordot(z, F_coefficients[0], axes=1)


@pytest.mark.parametrize("n, m", SIZES, ids=[f"n{n}m{m}" for n, m in SIZES])
def test_theorem1_lmi_is_what_policy_lmi_assembles(n, m):
    _, _, f_stability, f_gain, _, _ = _lambdified(n, m, "general")
    rng = np.random.default_rng(1000 * n + m)
    for _ in range(DRAWS):
        data = _draw(rng, n, m)
        lmi = _policy_lmi(data, "general")
        assert lmi.uses_gamma1 and lmi.stability_size == 3 * n
        # beta of Theorem 1 is ||D||_2 (erratum E7)
        assert np.isclose(lmi.beta, np.linalg.norm(data["D"], 2), rtol=1e-12)
        values, _ = _symbolic_values(data, lmi, "general")
        expected_F = np.asarray(f_stability(*values), dtype=float)
        expected_G = np.asarray(f_gain(*values), dtype=float)
        F, G, F_affine = _numeric(lmi, data)
        assert _close(F, expected_F), np.max(np.abs(F - expected_F))
        assert _close(F_affine, expected_F), np.max(np.abs(F_affine - expected_F))
        assert _close(G, expected_G), np.max(np.abs(G - expected_G))


@pytest.mark.parametrize("n, m", SIZES, ids=[f"n{n}m{m}" for n, m in SIZES])
def test_theorem2_lmi_is_what_policy_lmi_assembles(n, m):
    _, _, f_stability, f_gain, _, _ = _lambdified(n, m, "frequent")
    D_sym = dv.symbolic_matrix("d", n, n, symmetric=True, nonnegative=True)
    rng = np.random.default_rng(2000 * n + m)
    for draw in range(DRAWS):
        data = _draw(rng, n, m)
        if draw == 0 and n > 1:
            data["x"][0] = 0.0  # Definition 1's tie rule: x_i x_j = 0 reads as >= 0
        lmi = _policy_lmi(data, "frequent")
        assert not lmi.uses_gamma1 and lmi.stability_size == 2 * n
        # C = maximize(ΔP, x) by the registry's Definition 1, with sign(0) = +1
        signs = [1 if v >= 0 else -1 for v in data["x"]]
        C_sym = dv.maximize_symbolic(-D_sym, D_sym, signs)
        binding: dict = {}
        _bind(binding, D_sym, data["D"])
        C_expected = np.asarray(sp.lambdify(sorted(binding, key=str), C_sym, "numpy")(
            *[binding[s] for s in sorted(binding, key=str)]), dtype=float)
        assert _close(lmi.C, C_expected)
        # H_i bounds ΔPBK_i + K_i^TB^TΔP along x at most as loosely as the registry's
        # maximize([-E, E], x) with E = D|G| + |G|^T D (check theorem2_bound_Hi)
        G_abs = np.abs(data["B"] @ data["K_current"])
        E = data["D"] @ G_abs + G_abs.T @ data["D"]
        x = data["x"]
        H_registry = np.outer(signs, signs) * E
        assert x @ lmi.H_i @ x <= x @ H_registry @ x + 1e-12 * max(1.0, np.abs(E).max())
        assert np.all(np.abs(lmi.H_i) <= E + 1e-12)
        values, _ = _symbolic_values(data, lmi, "frequent")
        expected_F = np.asarray(f_stability(*values), dtype=float)
        expected_G = np.asarray(f_gain(*values), dtype=float)
        F, G, F_affine = _numeric(lmi, data)
        assert _close(F, expected_F), np.max(np.abs(F - expected_F))
        assert _close(F_affine, expected_F), np.max(np.abs(F_affine - expected_F))
        assert _close(G, expected_G), np.max(np.abs(G - expected_G))


@pytest.mark.parametrize("mode", ["general", "frequent"])
def test_bridge_detects_a_different_lmi(mode):
    """The comparison has teeth: ``alpha_bound="young"`` (not the paper's H) differs."""
    n, m = 2, 1
    _, _, f_stability, _, _, _ = _lambdified(n, m, mode)
    data = _draw(np.random.default_rng(7), n, m)
    lmi = _policy_lmi(data, mode, alpha_bound="young")
    values, _ = _symbolic_values(data, lmi, mode)
    F, _, _ = _numeric(lmi, data)
    difference = np.asarray(f_stability(*values), dtype=float) - F
    # the paper's H has I where "young" has I/2: the U (or V) block differs by (alpha/2) I
    assert np.allclose(difference[:n, :n], data["alpha"] / 2 * np.eye(n), rtol=1e-12, atol=1e-12)
    assert np.allclose(difference[n:, :], 0.0, atol=1e-12)
