"""The 95 % Wilson score interval of ``mcdpr benchmark``'s success rate."""

from __future__ import annotations

import math

import pytest

from agents import benchmark as bm


@pytest.mark.parametrize(("k", "n", "lo", "hi"), [
    (0, 10, 0.0, 0.27753),  # the roots of (k/n − p)² = z² p(1 − p) / n
    (5, 10, 0.23659, 0.76341),
    (10, 10, 0.72247, 1.0),
    (1, 100, 0.00177, 0.05449),
    (81, 120, 0.58690, 0.75224),
])
def test_wilson_interval_known_values(k: int, n: int, lo: float, hi: float) -> None:
    got = bm.wilson_interval(k, n)
    assert got == pytest.approx((lo, hi), abs=5e-5)


def test_wilson_interval_edges_and_bad_input() -> None:
    assert all(math.isnan(v) for v in bm.wilson_interval(0, 0))
    with pytest.raises(ValueError, match="wilson_interval"):
        bm.wilson_interval(11, 10)
    with pytest.raises(ValueError, match="wilson_interval"):
        bm.wilson_interval(-1, 10)


def test_summary_and_table_show_the_interval() -> None:
    rows = [{"agent": "a", "success": i < 5, "collision": False, "tipping": False,
             "path_length_m": 1.0, "sim_time_s": 2.0, "gamma_avg": 1.0, "compute_s": 0.1}
            for i in range(10)]
    (s,) = bm.summary(rows)
    assert (s["success_lo_pct"], s["success_hi_pct"]) == pytest.approx((23.659, 76.341), abs=5e-3)
    assert "| a | 10 | 50 [24, 76] |" in bm.table_markdown([s])
    assert bm.summary_csv([s]).splitlines()[0].split(",")[2:5] == [
        "success_pct", "success_lo_pct", "success_hi_pct"]


def test_benchmark_runs_at_a_difficulty_and_refuses_a_bad_one(tmp_path, capsys) -> None:
    from mcdpr_gym.cli import main

    out = tmp_path / "bench"
    assert main(["benchmark", "--agents", "zero", "--episodes", "2", "--max-episode-steps", "5",
                 "--difficulty", "0", "--out", str(out), "--jobs", "1", "--quiet"]) == 0
    table = (out / "table.md").read_text()
    assert "| zero | 2 | 0 [0, 66] |" in table and "difficulty-0 scenarios" in table
    assert (out / "summary.csv").read_text().startswith("agent,episodes,success_pct")
    journal = (out / "episodes.jsonl").read_text()
    assert '"difficulty": 0' in journal
    capsys.readouterr()
    assert main(["benchmark", "--agents", "zero", "--episodes", "1", "--difficulty", "5",
                 "--out", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--difficulty" in err[0]
