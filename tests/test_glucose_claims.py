"""The paper's claims as statistics over seeds (robustlmi.apps.glucose_claims).

Short runs (fasting 30 min, a 2-hour meal day with breakfast) on three seeds and two noisy
cases; every share is recomputed here from the per-seed rows the result returns.
"""

from __future__ import annotations

import numpy as np
import pytest

from robustlmi.apps import glucose_claims as gc
from robustlmi.exceptions import InvalidInputError

SEEDS = (0, 1, 2)
CASES = (3, 4)


@pytest.fixture(scope="module")
def result():
    return gc.claims_statistics(SEEDS, cases=CASES, fasting_hours=0.5, meal_hours=2.0,
                                progress=False)


def _rows(result, case):
    chosen = {r["seed"]: r for r in result.rows if r["case"] == case}
    return [chosen[s] for s in SEEDS]


def _stat(result, claim, case):
    (s,) = [s for s in result.statistics if s.claim == claim and s.case == case]
    return s


def test_structure(result):
    assert result.seeds == SEEDS and result.cases == CASES
    assert sorted((r["seed"], r["case"]) for r in result.rows) == sorted(
        (s, c) for s in SEEDS for c in CASES)
    claims = {s.claim for s in result.statistics}
    assert {"robust-stable", "optimal-unstable", "settling-10", "settling-5",
            "no-hypoglycaemia", "ordering-insulin", "ordering-reduction"} <= claims
    for s in result.statistics:
        assert len(s.values) <= len(SEEDS)
        if s.holds is None:
            assert s.share is None
        else:
            assert len(s.holds) == len(SEEDS) and 0.0 <= s.share <= 1.0
        if s.values:
            lo, hi = s.spread
            assert lo <= s.mean <= hi and lo <= s.iqr[0] <= s.iqr[1] <= hi
    assert len(result.table()) == 2 + len(result.statistics)


def test_shares_agree_with_the_per_seed_rows(result):
    lo, hi = gc.SETTLING_WINDOW_MIN
    for case in CASES:
        rows = _rows(result, case)
        expected = {
            "robust-stable": [r["robust_stable"] for r in rows],
            "optimal-unstable": [not r["optimal_stable"] for r in rows],
            "settling-10": [r["settling_10_min"] is not None and lo <= r["settling_10_min"] <= hi
                            for r in rows],
            "settling-5": [r["settling_5_min"] is not None and lo <= r["settling_5_min"] <= hi
                           for r in rows],
            "no-hypoglycaemia": [r["meals_min_bg_mg_dl"] >= 70.0 for r in rows],
        }
        for claim, holds in expected.items():
            s = _stat(result, claim, case)
            assert list(s.holds) == holds, claim
            assert s.share == pytest.approx(np.mean(holds)), claim
        s = _stat(result, "robust-stable", case)
        assert s.mean == pytest.approx(np.mean([r["robust_accepted"] for r in rows]))
        s = _stat(result, "no-hypoglycaemia", case)
        assert s.spread == (min(r["meals_min_bg_mg_dl"] for r in rows),
                            max(r["meals_min_bg_mg_dl"] for r in rows))
        diverged = [r["optimal_diverged_at_min"] for r in rows
                    if r["optimal_diverged_at_min"] is not None]
        assert list(_stat(result, "optimal-unstable", case).values) == diverged
    by_seed = {s: {r["case"]: r for r in result.rows if r["seed"] == s} for s in SEEDS}
    for name, key in (("insulin", "meals_mean_insulin"),
                      ("reduction", "meals_peak_reduction_mg_dl")):
        holds = [by_seed[s][3][key] > by_seed[s][4][key] for s in SEEDS]
        s = _stat(result, f"ordering-{name}", None)
        assert list(s.holds) == holds and s.share == pytest.approx(np.mean(holds))
        assert list(s.values) == pytest.approx(
            [by_seed[x][3][key] - by_seed[x][4][key] for x in SEEDS])


def test_trivially_K0_is_said(result):
    for case in CASES:
        rows = _rows(result, case)
        trivial = sum(r["robust_accepted"] == 0 for r in rows)
        note = _stat(result, "robust-stable", case).note
        assert (f"no update accepted in {trivial} of {len(SEEDS)} seeds" in note) == (trivial > 0)


def test_bad_input_is_refused():
    with pytest.raises(InvalidInputError, match="seeds"):
        gc.claims_statistics([], progress=False)
    with pytest.raises(InvalidInputError, match="seeds"):
        gc.claims_statistics([1, 1], progress=False)
    with pytest.raises(InvalidInputError, match="cases"):
        gc.claims_statistics([0], cases=(1,), progress=False)
    with pytest.raises(InvalidInputError, match="cases"):
        gc.claims_statistics([0], cases=(1, 5), progress=False)


def test_cli_writes_the_fragment_with_its_command(tmp_path, capsys):
    argv = ["--seeds", "2", "--cases", "3", "4", "--fasting-hours", "0.5", "--meal-hours",
            "0.5", "--no-progress", "--docs", str(tmp_path), "--json", str(tmp_path / "c.json")]
    assert gc.main(argv) == 0
    text = (tmp_path / "glucose-claims.md").read_text(encoding="utf-8")
    first = text.splitlines()[0]
    assert first == ("<!-- written by: python -m robustlmi.apps.glucose_claims "
                     + " ".join(argv) + "; do not edit -->")
    assert "seeds 0–1" in text and "| paper's claim |" in text
    assert (tmp_path / "c.json").stat().st_size > 0
    assert "docs fragment written" in capsys.readouterr().out
