"""The paper's glucose study (Section 3): every scenario, case and controller, its eight figures
and summary (``make demo``).

A thin entry point: the study is :mod:`robustlmi.apps.glucose_reproduction`.
Run it with ``--help`` for its options.
"""

from robustlmi.apps.glucose_reproduction import main

if __name__ == "__main__":
    raise SystemExit(main())
