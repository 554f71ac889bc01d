"""Robust RL against optimal RL on a 2-state plant that is unstable in open loop.

A thin entry point: the study is :mod:`robustlmi.apps.learning_demo`.
Run it with ``--help`` for its options.
"""

from robustlmi.apps.learning_demo import main

if __name__ == "__main__":
    raise SystemExit(main())
