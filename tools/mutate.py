"""Mutation suite: unsound edits to the library that the fast tests must kill.

Each mutation is a list of exact text replacements in ``robustlmi/``, each of which breaks a
step that a certificate rests on (a bound of Lemmas 2-3, a vertex, a refusal, the verification
of errata E9, ...). For every mutation the script copies the repository into a temporary
directory (the working tree is never edited), applies the edit, checks that the mutant still
imports, runs the fast test subset :data:`FAST_TESTS` on it, and records the tests that fail.
A mutation is *killed* when at least one test fails by assertion (pytest exit code 1); a
mutant that no longer imports, or a replacement whose text is not found (the library moved
on: update the mutation), is an error of the suite, not a kill. An unmutated copy is run
first and must pass.

Run with ``make test-mutation`` (not part of CI: about a minute for the unmutated copy, then
seconds to a minute per mutation)::

    python tools/mutate.py                  # every mutation; exit 1 unless all are killed
    python tools/mutate.py --list           # the mutations and what they break
    python tools/mutate.py --only frequent-drops-H_i beta4-block

The table printed at the end (Markdown) lists each mutation and the test that killed it first
(``--all-killers``: every test of the subset that fails on it; slower).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Mutation", "MUTATIONS", "FAST_TESTS", "apply", "run_mutation", "main"]

ROOT = Path(__file__).resolve().parents[1]

#: The fast subset every mutant is run against: the adversarial certificate tests and the
#: checks of the critic, the interval bounds, the direct design and the update's refusals
#: (about a minute in all). One subset for every mutation, so no test is chosen for one edit.
FAST_TESTS = (
    "tests/test_adversarial.py",
    "tests/test_update.py",
    "tests/test_intervals_bounds.py",
    "tests/test_critic.py",
    "tests/test_direct_design.py",
)


@dataclass(frozen=True)
class Mutation:
    """One unsound edit: ``edits`` are ``(path, old, new, count)``, ``count`` the number of
    occurrences of ``old`` that must be found and replaced (``None``: at least one, all)."""

    name: str
    breaks: str
    edits: tuple[tuple[str, str, str, int | None], ...]


POLICY = "robustlmi/lmi/_policy.py"
STRUCTURED = "robustlmi/solvers/structured.py"

MUTATIONS = (
    # ------------------------------------------------------------------ the audit's three
    Mutation("frequent-drops-H_i",
             "Theorem 2 / Eq. (30): frequent mode without the Lemma 3 bound H_i on "
             "dP B K_i + K_i^T B^T dP",
             ((POLICY, "            M0 = M0 + H_i\n", "", 1),)),
    Mutation("beta4-block",
             "errata E5: the printed third block [beta; 0; -(gamma1/beta^2) I] (Schur term "
             "beta^4/gamma1) in the LMI, its Schur complement and the structured solver",
             ((POLICY, "F[2 * n :, 2 * n :] = -gamma1 * identity",
               "F[2 * n :, 2 * n :] = -(gamma1 / self.beta**2) * identity", 1),
              (POLICY, "(self.beta**2 / gamma1) * np.eye(n)",
               "(self.beta**4 / gamma1) * np.eye(n)", 1),
              (STRUCTURED, "self.beta**2 / gamma1", "self.beta**4 / gamma1", None),
              (STRUCTURED, "value -= 2.0 * lmi.beta * np.sqrt(",
               "value -= 2.0 * lmi.beta**2 * np.sqrt(", 1))),
    Mutation("M-without-beta2-gamma2",
             "Eq. (20): M without beta^2 gamma2 I (the Young bound of -(dP B K + K^T B^T dP)), "
             "in the LMI and the structured solver",
             ((POLICY, " + self.beta**2 * gamma2 * np.eye(self.n)  # M, Eq. (20)",
               "  # M, Eq. (20)", 1),
              (STRUCTURED, "(self.Jt - self.beta**2 * self.Et) if self.general",
               "self.Jt if self.general", 1),
              (STRUCTURED, "gamma2 * (self.J - self.beta**2 * np.eye(self.lmi.n))",
               "gamma2 * self.J", 1),
              (STRUCTURED, "return value, trace_jz - lmi.beta**2 * trace_z",
               "return value, trace_jz", 1))),
    # ------------------------------------------------------------------ further unsound edits
    Mutation("alpha-dP-bound-dropped",
             "Theorem 1 / Eq. (21): the weight of alpha is P_hat alone (alpha dP unbounded)",
             (("robustlmi/bounds.py", "H = P_hat + (beta**2 / 2 + 1.0) * identity",
               "H = P_hat", 1),)),
    Mutation("beta-is-max-entry",
             "errata E7: beta = max D_ij instead of ||D||_2 (underestimates the norm of dP)",
             (("robustlmi/intervals.py",
               "return float(np.linalg.eigvalsh(0.5 * (D + D.T))[-1])",
               "return float(np.max(D))", 1),)),
    Mutation("lemma3-radius-sign",
             "Lemma 3: H_i takes the lower end of the interval where z_i z_j >= 0 (wrong sign "
             "of the radius of dP B K_i + K_i^T B^T dP)",
             (("robustlmi/bounds.py", "H_i = _maximize(-radius, radius, s)",
               "H_i = _maximize(radius, -radius, s)", 1),)),
    Mutation("schur-block-transposed",
             "Theorem 1: the Schur term K^T B^T B K / gamma2 transposed to B K K^T B^T / gamma2 "
             "(and the coupling blocks swapped)",
             ((POLICY, "base = base + BK.T @ BK / gamma2", "base = base + BK @ BK.T / gamma2", 1),
              (POLICY, "F[n : 2 * n, :n] = BK\n        F[:n, n : 2 * n] = BK.T",
               "F[n : 2 * n, :n] = BK.T\n        F[:n, n : 2 * n] = BK", 1))),
    Mutation("vertex-rate-of-best-vertex",
             "vertex mode: the reported rate is the largest over the box vertices, not the "
             "smallest",
             (("robustlmi/lmi/_vertex.py",
               "return float(self._rates(self.stability_stack(K, 0.0), self._P_stack()).min())",
               "return float(self._rates(self.stability_stack(K, 0.0), self._P_stack()).max())",
               1),)),
    Mutation("vertex-mode-two-vertices",
             "vertex mode: only the two corners P_hat + D and P_hat - D of the box",
             (("robustlmi/intervals.py",
               "    vertices = np.repeat(P_hat[None], 2**k, axis=0)\n",
               "    signs = signs[[0, -1]]\n    vertices = np.repeat(P_hat[None], 2, axis=0)\n",
               1),)),
    Mutation("vertex-cost-counted-twice",
             "vertex mode, Lemma 1: the decrease with -2 K_i^T R K_i (the cost counted twice)",
             (("robustlmi/lmi/_vertex.py",
               "M0 = -self.Q - self.K_current.T @ self.R @ self.K_current + PBKi",
               "M0 = -self.Q - 2 * self.K_current.T @ self.R @ self.K_current + PBKi", 1),)),
    Mutation("entrywise-young-term-dropped",
             "entrywise mode, errata E22: the certified form without V^T diag(b) V "
             "(b_j = sum_i D_ij / lambda_ij set to 0)",
             (("robustlmi/lmi/_entrywise.py",
               "b = np.bincount(cols, weights=inverse, minlength=self.n)",
               "b = 0.0 * np.bincount(cols, weights=inverse, minlength=self.n)", 1),)),
    Mutation("saturation-vertex-dropped",
             "sector condition: only the nominal vertex theta = 1, the saturated ones dropped",
             (("robustlmi/lmi/_gain.py", "for mask in range(2 ** channels.size):",
               "for mask in range(1):", 1),)),
    Mutation("gain-constraints-ignored",
             "gain constraints left out of the LMI and of the verification",
             (("robustlmi/lmi/_gain.py", "        if self.constraints is None:\n"
               "            return np.zeros((0, self.n_variables)), np.zeros(0)",
               "        if True:\n"
               "            return np.zeros((0, self.n_variables)), np.zeros(0)", 1),
              ("robustlmi/update.py",
               "violation = constraints.violation(K_new) if constraints is not None else",
               "violation = constraints.violation(K_new) if False else", 1))),
    Mutation("verify-tolerance-loosened",
             "errata E9: the verification's tolerance 10 x the backend's -> 1e7 x",
             (("robustlmi/config.py", '"update.verify_factor": 10.0,',
               '"update.verify_factor": 1e7,', 1),)),
    Mutation("box-refusal-skipped",
             "errata E8: an update on a box that holds indefinite P is not refused",
             (("robustlmi/update.py", "    if box_min <= _box_floor(args):\n",
               "    if False:\n", 1),)),
    Mutation("rohn-one-vertex",
             "errata E8: the exact box test looks at one sign vector instead of 2^(n-1)",
             (("robustlmi/intervals.py",
               "codes = np.arange(2 ** (n - 1))[:, None]", "codes = np.arange(1)[:, None]", 1),)),
    Mutation("quantile-one-sided",
             "Eq. (15) / errata E2: the two-sided quantile q_{1-theta/2} replaced by "
             "q_{1-theta}",
             (("robustlmi/critic.py", "return float(special.ndtri(1.0 - theta / 2.0))",
               "return float(special.ndtri(1.0 - theta))", 1),
              ("robustlmi/critic.py", "return float(special.stdtrit(dof, 1.0 - theta / 2.0))",
               "return float(special.stdtrit(dof, 1.0 - theta))", 1))),
    Mutation("direct-mu-rho2-dropped",
             "direct design (errata E23, Petersen's lemma): the mu rho^2 I term dropped from "
             "the LMI and from the exact rate",
             (("robustlmi/direct.py", "M + mu[v] * self.rho**2 * np.eye(n)", "M", 1),
              ("robustlmi/direct.py", "S0 + mu * rho**2 * inner + gram / mu",
               "S0 + gram / mu", 1))),
)


def apply(root: Path, mutation: Mutation) -> None:
    """Apply ``mutation`` to the copy at ``root`` (raises if a text is not found as stated)."""
    for path, old, new, count in mutation.edits:
        file = root / path
        text = file.read_text(encoding="utf-8")
        found = text.count(old)
        if (count is None and found == 0) or (count is not None and found != count):
            raise RuntimeError(f"{mutation.name}: {path}: expected {count or '>= 1'} "
                               f"occurrence(s) of {old!r}, found {found}; update the mutation")
        file.write_text(text.replace(old, new), encoding="utf-8")


def _copy(destination: Path, source: Path = ROOT) -> Path:
    """The library, its tests and the files they read, copied from ``source`` to
    ``destination``."""
    ignore = shutil.ignore_patterns("__pycache__", ".pytest_cache", ".hypothesis", "_build",
                                    "_generated", "auto_tutorials", "api")
    for name in ("robustlmi", "tests", "docs"):
        shutil.copytree(source / name, destination / name, ignore=ignore)
    for name in ("pyproject.toml", "README.md", "CHANGELOG.md"):
        shutil.copy2(source / name, destination / name)
    return destination


def _pytest(root: Path, tests, python: str, first: bool) -> tuple[int, list[str], str]:
    """Run ``tests`` in ``root`` with its copy of the library first on the path (stopping at
    the first failure when ``first``); the exit code, the failing test ids and the tail of
    the output."""
    env = dict(os.environ, PYTHONPATH=str(root), PYTHONDONTWRITEBYTECODE="1")
    command = [python, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-o", "addopts=",
               "-rf", *(["-x"] if first else []), *tests]
    done = subprocess.run(command, cwd=root, env=env, capture_output=True, text=True)
    failed = sorted(set(re.findall(r"^FAILED (\S+)", done.stdout, flags=re.MULTILINE)))
    return done.returncode, failed, "\n".join(done.stdout.splitlines()[-15:])


def _imports(root: Path, python: str) -> bool:
    env = dict(os.environ, PYTHONPATH=str(root), PYTHONDONTWRITEBYTECODE="1")
    code = ("import robustlmi, robustlmi.update, robustlmi.direct, robustlmi.critic; "
            f"assert robustlmi.__file__.startswith({str(root)!r})")
    return subprocess.run([python, "-c", code], cwd=root, env=env,
                          capture_output=True).returncode == 0


def run_mutation(mutation: Mutation | None, tests=FAST_TESTS,
                 python: str = sys.executable, source: Path = ROOT,
                 first: bool = True) -> dict:
    """Run ``tests`` on a fresh copy of ``source`` with ``mutation`` applied (``None``:
    unmutated), stopping at the first failing test when ``first``.

    Returns a dict with ``name``, ``killed`` (bool), ``returncode``, ``failed`` (test ids),
    ``seconds`` and ``tail`` (the end of pytest's output).
    """
    start = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="robustlmi-mutant-") as tmp:
        root = _copy(Path(tmp) / "repo", source)
        if mutation is not None:
            apply(root, mutation)
        if not _imports(root, python):
            raise RuntimeError(f"{getattr(mutation, 'name', 'baseline')}: the copy does not "
                               "import; a mutation must change behaviour, not break syntax")
        code, failed, tail = _pytest(root, tests, python, first and mutation is not None)
    if code not in (0, 1):
        raise RuntimeError(f"{getattr(mutation, 'name', 'baseline')}: pytest exited {code} "
                           f"(collection or usage error, not a kill):\n{tail}")
    return dict(name=getattr(mutation, "name", "baseline"), killed=code == 1,
                returncode=code, failed=failed, seconds=time.monotonic() - start, tail=tail)


def _short(test_id: str) -> str:
    path, _, name = test_id.partition("::")
    return f"{Path(path).stem}::{name}"


def table(results) -> str:
    """The Markdown table mutation -> killed -> killing tests."""
    lines = ["| mutation | what it breaks | killed | killing tests |", "|---|---|---|---|"]
    by_name = {m.name: m for m in MUTATIONS}
    for r in results:
        killers = ", ".join(f"`{_short(t)}`" for t in r["failed"]) or "-"
        lines.append(f"| `{r['name']}` | {by_name[r['name']].breaks} | "
                     f"{'yes' if r['killed'] else '**NO**'} ({len(r['failed'])}) | {killers} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--list", action="store_true", help="list the mutations and exit")
    parser.add_argument("--only", nargs="+", metavar="NAME", help="run only these mutations")
    parser.add_argument("--tests", nargs="+", default=list(FAST_TESTS),
                        help="the test subset (default: %(default)s)")
    parser.add_argument("--all-killers", action="store_true",
                        help="run the whole subset on every mutant and list every test that "
                             "fails (default: stop at the first failure)")
    parser.add_argument("--skip-baseline", action="store_true",
                        help="do not run the unmutated copy first (it must pass: a kill "
                             "means nothing otherwise; skip it only when it was just run)")
    parser.add_argument("--python", default=sys.executable,
                        help="interpreter with the test dependencies (default: this one)")
    args = parser.parse_args(argv)
    if args.list:
        for m in MUTATIONS:
            print(f"{m.name}: {m.breaks}")
        return 0
    chosen = list(MUTATIONS)
    if args.only:
        unknown = set(args.only) - {m.name for m in MUTATIONS}
        if unknown:
            parser.error(f"unknown mutation(s): {sorted(unknown)}")
        chosen = [m for m in MUTATIONS if m.name in args.only]
    with tempfile.TemporaryDirectory(prefix="robustlmi-snapshot-") as tmp:
        # one snapshot of the working tree, so that edits made during the run change nothing
        snapshot = _copy(Path(tmp) / "repo")
        return _run_all(chosen, args, snapshot)


def _run_all(chosen, args, snapshot: Path) -> int:
    first = not args.all_killers
    if not args.skip_baseline:
        baseline = run_mutation(None, args.tests, args.python, snapshot)
        if baseline["killed"]:
            print(f"the unmutated copy fails {baseline['failed']}:\n{baseline['tail']}")
            return 2
        print(f"baseline: the unmutated copy passes ({baseline['seconds']:.0f} s)", flush=True)
    results = []
    for k, mutation in enumerate(chosen, 1):
        result = run_mutation(mutation, args.tests, args.python, snapshot, first)
        results.append(result)
        verdict = f"killed by {len(result['failed'])} test(s)" if result["killed"] else "SURVIVED"
        print(f"[{k}/{len(chosen)}] {mutation.name}: {verdict} ({result['seconds']:.0f} s)",
              flush=True)
    print()
    print(table(results))
    survivors = [r["name"] for r in results if not r["killed"]]
    print(f"\n{len(results) - len(survivors)} of {len(results)} mutations killed"
          + (f"; survived: {survivors}" if survivors else ""))
    return 1 if survivors else 0


if __name__ == "__main__":
    sys.exit(main())
