"""The cohort × controller study on simglucose's virtual patients (``docs/simglucose.md`` §6).

A thin entry point: the study is :func:`robustlmi.apps.simglucose_study.cohort_main`.
Run it with ``--help`` for its options; the full run (all cohorts, both readings of ``u``,
five random meal scenarios plus the fixed day, every controller) is::

    python examples/simglucose_cohorts.py --jobs 2 --docs docs/results
"""

import os

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

from robustlmi.apps.simglucose_study import cohort_main  # noqa: E402

if __name__ == "__main__":
    raise SystemExit(cohort_main())
