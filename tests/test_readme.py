"""The README's code runs as written and prints a certified gain."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_quickstart_runs_and_certifies(capsys):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)
    assert blocks, "README has no python block"
    namespace: dict = {}
    exec(compile(blocks[0], str(README), "exec"), namespace)  # noqa: S102
    result = namespace["result"]
    assert result.success and result.decay_rate > 0
    from robustlmi import analysis

    P = analysis.value_kernel(namespace["A"], namespace["B"], namespace["K0"], namespace["Q"],
                              namespace["R"])
    if namespace["estimate"].covers(P):
        assert analysis.certificate_residual(namespace["A"], namespace["B"], result.K, P,
                                             result.decay_rate) <= 1e-7 * np.abs(P).max()
    assert capsys.readouterr().out.startswith("True")
