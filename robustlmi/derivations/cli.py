"""The command line: ``python -m robustlmi.derivations``.

``--only NAME`` (repeatable or comma-separated) runs a subset, ``--list`` lists the checks,
``--latex PATH`` writes the statements page, ``-v`` prints what each check proved. The last
line of a run is ``N passed, M failed``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from .markdown import render_markdown
from .registry import CHECKS, get_check

__all__ = ["main"]

def main(argv: Sequence[str] | None = None) -> int:
    """Command line entry point: ``python -m robustlmi.derivations``.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments (defaults to ``sys.argv[1:]``). ``--only NAME`` (repeatable or
        comma-separated) restricts the run, ``--latex PATH`` writes the statements page and
        exits, ``--list`` lists the checks, ``-v`` prints the detail of every check.

    Returns
    -------
    int
        0 if every check passed, 1 if any failed, 2 on a usage error.

    Notes
    -----
    Prints one ``PASS``/``FAIL`` line per check with its paper reference, then the total
    time, and last the line ``N passed, M failed``.

    References
    ----------
    Ngo & Godtliebsen (all derivations); the errata page, ``docs/errata.md``.

    Raises
    ------
    SystemExit
        From :mod:`argparse`, for unknown options.

    Examples
    --------
    >>> import contextlib, io
    >>> with contextlib.redirect_stdout(io.StringIO()) as out:
    ...     code = main(["--only", "lemma2_identity"])
    >>> code, out.getvalue().strip().splitlines()[-1]
    (0, '1 passed, 0 failed')
    """
    parser = argparse.ArgumentParser(
        prog="python -m robustlmi.derivations",
        description="Verify every derivation of Ngo & Godtliebsen symbolically (sympy).",
    )
    parser.add_argument("--only", action="append", metavar="NAME", help="run only NAME")
    parser.add_argument("--latex", metavar="PATH", help="write the statements page to PATH")
    parser.add_argument("--list", action="store_true", help="list the checks and exit")
    parser.add_argument("-v", "--verbose", action="store_true", help="print every detail")
    args = parser.parse_args(None if argv is None else list(argv))

    if args.latex:
        path = Path(args.latex)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(render_markdown(), encoding="utf-8")
        print(f"wrote {path} ({len(CHECKS)} checks)")
        return 0
    if args.list:
        for c in CHECKS:
            print(f"{c.name:<36} {c.kind:<21} {c.reference}")
        return 0
    names = None
    if args.only:
        names = [n.strip() for item in args.only for n in item.split(",") if n.strip()]
        unknown = [n for n in names if n not in {c.name for c in CHECKS}]
        if unknown:
            print(f"unknown check(s): {', '.join(unknown)}", file=sys.stderr)
            return 2

    start = time.perf_counter()
    checks = CHECKS if names is None else tuple(get_check(n) for n in names)
    n_pass = n_fail = 0
    for check in checks:
        r = check.verify()
        status = "PASS" if r.passed else "FAIL"
        n_pass += r.passed
        n_fail += not r.passed
        print(f"{status}  {r.name:<36} {r.kind:<21} {r.seconds:6.2f} s  residual {r.residual:.3g}")
        print(f"      {r.reference}")
        if args.verbose or not r.passed:
            for line in r.detail.splitlines():
                print(f"        {line}")
        sys.stdout.flush()
    print(f"Total time: {time.perf_counter() - start:.2f} s")
    print(f"{n_pass} passed, {n_fail} failed")
    return 0 if n_fail == 0 else 1
