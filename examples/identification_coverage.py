"""Coverage of the identified set for ``A`` (the box and the spectral ball) against nominal
(``docs/errata.md``, E23).

A thin entry point: the study is :mod:`robustlmi.apps.identification_coverage`.
Run it with ``--help`` for its options.
"""

import os

# Tiny dense problems: several BLAS threads per process only contend for the cores.
for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

from robustlmi.apps.identification_coverage import main  # noqa: E402

if __name__ == "__main__":
    raise SystemExit(main())
