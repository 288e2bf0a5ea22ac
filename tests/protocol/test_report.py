"""The report against a small example computed by hand."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
from relay_testing import record, write_results

from swarm_relay.reference import REFERENCE_TIME, reference_cell, reference_runs, seed_of_run
from swarm_relay.report import (
    bounds,
    fidelity_rows,
    median_ci,
    reference_tests,
    render_markdown,
    summarise,
    welch_tests,
    write_report,
)

RW_TIMES = [100, 200, 300, 400]
HR_TIMES = [200, 400, 600, 10_000]  # the last never connected (censored at the budget)


def _example() -> list[dict]:
    recs = [record("random-walk", "2x5", 10, 2 + i, t, distance=10.0 * (i + 1)) for i, t in enumerate(RW_TIMES)]
    recs += [record("home-route", "2x5", 10, 2 + i, t, connected=t < 10_000, distance=5.0)
             for i, t in enumerate(HR_TIMES)]
    return recs


def test_summary_statistics_by_hand() -> None:
    rw, hr = summarise(_example())  # report order: random walk first
    assert (rw.controller, hr.controller) == ("random-walk", "home-route")
    # random walk: sorted 100 200 300 400 -> median 250; Q1 at position 0.75: 100 + 0.75 * 100 = 175; Q3 325
    assert (rw.time_median, rw.time_q1, rw.time_q3, rw.time_mean) == (250, 175, 325, 250)
    assert (rw.connected, rw.runs, rw.success_rate) == (4, 4, 1.0)
    assert (rw.distance_median, rw.distance_mean) == (25.0, 25.0)
    # pre-programmed: 200 400 600 10000 -> median 500; Q1 200 + 0.75 * 200 = 350; Q3 600 + 0.25 * 9400 = 2950
    assert (hr.time_median, hr.time_q1, hr.time_q3, hr.time_mean) == (500, 350, 2950, 2800)
    assert (hr.connected, hr.success_rate) == (3, 0.75)


def test_welch_t_tests_by_hand() -> None:
    time_t, dist_t = welch_tests(_example())
    # time: var_a = 50000 / 3, var_b = 69.2e6 / 3; se^2 = var_a / 4 + var_b / 4 = 5,770,833.3
    se2 = 50_000 / 3 / 4 + 69.2e6 / 3 / 4
    assert time_t.metric == "time" and (time_t.a, time_t.b) == ("random-walk", "home-route")
    assert time_t.t == pytest.approx((250 - 2800) / math.sqrt(se2))  # -1.0615
    assert time_t.t == pytest.approx(-1.0615, abs=1e-4)
    df = se2**2 / ((50_000 / 3 / 4) ** 2 / 3 + (69.2e6 / 3 / 4) ** 2 / 3)
    assert time_t.df == pytest.approx(df) and time_t.df == pytest.approx(3.0043, abs=1e-4)
    from scipy import stats

    assert time_t.p == pytest.approx(2 * stats.t.sf(abs(time_t.t), df))
    # distance: b has zero variance, so se^2 = var_a / 4 = 41.667, t = 20 / 6.455 = 3.0984, df = 3 exactly
    assert dist_t.t == pytest.approx(20 / math.sqrt(500 / 3 / 4)) and dist_t.df == pytest.approx(3.0)


def test_markdown_tables_show_ours_the_reference_bounds_and_tests() -> None:
    text = render_markdown(_example())
    # the reference's cells from its shipped runs, with numpy's quartiles: random walk 2x5/10 7383.5 [4812.5,
    # 10000], pre-programmed 3377 [2677.25, 5436.75] (formatted to whole steps, half to even)
    assert "| random walk | 4 | 4/4 (100 %) | 250 [175, 325] | 250 | 7384 [4812, 10000] | 20/30 |" in text
    assert "| pre-programmed | 4 | 3/4 (75 %) | 500 [350, 2950] | 2800 | 3377 [2677, 5437] | 30/30 |" in text
    assert "| time | random walk | pre-programmed | 250 | 2800 | -1.062 | 3.0 |" in text
    lo, hi = median_ci(RW_TIMES)
    rlo, rhi = median_ci(reference_runs("2x5", 10, "random-walk"))
    assert f"| 2x5 | 10 | 250 ({lo:.0f}-{hi:.0f}), 4/4 | 7384 ({rlo:.0f}-{rhi:.0f}), 20/30 | 500 (" in text
    assert "at least 5 relays" in text and "kinematic floor 220 steps" in text
    # ratio of medians: 250 / 7384 = 0.03 (outside 1.5x), 500 / 3377 = 0.15
    assert f"| 2x5 | 10 | random walk | 250 ({lo:.0f}-{hi:.0f}) | 7384 ({rlo:.0f}-{rhi:.0f}) | 0.03 | **no** |" in text
    assert "0 of 2 cells within a factor 1.5" in text


def test_fidelity_rows_and_bounds() -> None:
    rows = fidelity_rows(summarise(_example()))
    assert [r["within"] for r in rows] == [False, False]
    assert bounds("2x5", 10) == (5, 220) and bounds("4x4", 20) == (5, 233)


def test_reference_data_are_the_shipped_runs() -> None:
    assert len(REFERENCE_TIME) == 18
    cell = reference_cell("4x4", 10, "random-walk")
    assert cell is not None and (cell.median, cell.connected, cell.runs) == (10000, 1, 30)
    assert reference_cell("4x4", 12, "random-walk") is None and reference_runs("4x4", 12, "random-walk") is None
    # 1,021 runs: 30 per heuristic cell; the pooled odNEAT re-runs (docs/task.md §6)
    assert sum(c.runs for c in REFERENCE_TIME.values()) == 1021
    pooled = {(a, n): (c.runs, c.median) for (a, n, k), c in REFERENCE_TIME.items() if k == "odneat"}
    assert pooled == {("2x5", 10): (90, 4111), ("2x5", 15): (150, 1144.5), ("2x5", 20): (90, 405),
                      ("4x4", 10): (71, 7524), ("4x4", 15): (60, 2363), ("4x4", 20): (200, 637.5)}
    # the heuristics' medians are the paper's (bit-exact reference runs)
    assert reference_cell("2x5", 10, "home-route").median == 3377
    assert reference_cell("4x4", 20, "random-walk").median == 1674
    runs = reference_runs("2x5", 20, "odneat")
    assert runs is not None and len(runs) == 90 and not runs.flags.writeable
    assert seed_of_run(0) == 2 and seed_of_run(29) == 31
    with pytest.raises(ValueError, match="non-negative"):
        seed_of_run(-1)


def test_write_report_files(tmp_path: Path) -> None:
    path = write_results(tmp_path / "r.jsonl", _example())
    files = write_report([path], tmp_path / "out")
    assert files.markdown.read_text() == files.text
    names = sorted(f.name for f in files.figures)
    assert names == ["distance_2x5.png", "distance_2x5.svg", "time_2x5.png", "time_2x5.svg"]
    assert all(f.stat().st_size > 1000 for f in files.figures)
    assert files.figures[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = list(csv.DictReader(files.summary_csv.read_text().splitlines()))
    assert [(r["controller"], float(r["time_median"]), r["ref_median"]) for r in rows] == [
        ("random-walk", 250.0, "7383.5"), ("home-route", 500.0, "3377.0")]
    welch = list(csv.DictReader(files.welch_csv.read_text().splitlines()))
    assert [w["metric"] for w in welch] == ["time", "distance"]
    mw = list(csv.DictReader((tmp_path / "out" / "mannwhitney.csv").read_text().splitlines()))
    assert [(m["controller"], int(m["n_ours"]), int(m["n_reference"])) for m in mw] == [
        ("random-walk", 4, 30), ("home-route", 4, 30)]


def test_median_ci_by_hand() -> None:
    # every bootstrap median of a sample lies between its smallest and largest value; the interval holds the
    # sample median; a constant sample's interval is that value; one value has none
    x = [100, 200, 300, 400, 500, 600, 700]
    lo, hi = median_ci(x)
    assert 100 <= lo <= 400 <= hi <= 700 and lo < hi
    assert median_ci(x) == (lo, hi)  # seeded: the same interval every time
    assert median_ci([10_000] * 30) == (10_000, 10_000)
    assert all(math.isnan(v) for v in median_ci([5]))
    # a large sample's interval is narrow: the median of 0..999 is 499.5, its 95 % interval about +-31
    lo, hi = median_ci(range(1000))
    assert 460 < lo < 499.5 < hi < 540


def test_mann_whitney_against_the_reference_runs() -> None:
    from scipy import stats

    ours = [100, 200, 300, 400]
    recs = [record("random-walk", "2x5", 10, 2 + i, t) for i, t in enumerate(ours)]
    (m,) = reference_tests(recs)
    ref = reference_runs("2x5", 10, "random-walk")
    # every one of our 4 runs is faster than every reference run: U = 0 for ours
    assert (m.n_ours, m.n_reference, m.u) == (4, 30, 0.0)
    assert m.p == pytest.approx(stats.mannwhitneyu(ours, ref, alternative="two-sided").pvalue) and m.p < 0.01
    assert m.median_reference == 7383.5 and m.median_ours == 250


def test_variants_are_reported_apart() -> None:
    recs = _example() + [dict(r, fidelity="reference", code_version="0.0.0+ref", env_version="0.0.0+ref")
                         for r in _example()]
    text = render_markdown(recs)
    assert "## Fidelity mode `default`" in text and "## Fidelity mode `reference`" in text
    assert len(summarise(recs)) == 4


def test_empty_results_are_refused(tmp_path: Path) -> None:
    path = write_results(tmp_path / "r.jsonl", [])
    with pytest.raises(ValueError, match="no runs to report"):
        write_report([path], tmp_path / "out")


def test_odneat_vs_pre_programmed_beside_the_papers_p_values() -> None:
    # odNEAT 100, 200, 300 vs pre-programmed 400, 500, 600 in 2x5 with 20 robots: equal variances 10,000, so
    # se^2 = 2 * 10,000 / 3, t = (200 - 500) / sqrt(6,666.7) = -3.674, df = 4.
    recs = [record("odneat", "2x5", 20, 2 + i, t) for i, t in enumerate([100, 200, 300])]
    recs += [record("home-route", "2x5", 20, 2 + i, t) for i, t in enumerate([400, 500, 600])]
    recs += [record("odneat", "4x4", 10, 2 + i, t) for i, t in enumerate([100, 200, 300])]
    recs += [record("home-route", "4x4", 10, 2 + i, t) for i, t in enumerate([100, 200, 300])]
    text = render_markdown(recs)
    from scipy import stats

    p = 2 * stats.t.sf(300 / math.sqrt(20_000 / 3), 4)
    assert f"| 2x5 | 20 | 200 | 500 | -3.674 | {p:.4g} | 2.603e-07 |" in text
    # identical samples: t = 0, p = 1; the paper found no significant difference at 10 robots
    assert "| 4x4 | 10 | 200 | 200 | 0.000 | 1 | > 0.05 (not significant) |" in text


def test_the_report_of_a_set_of_runs_does_not_depend_on_their_order(tmp_path: Path) -> None:
    """A sweep's workers append records as they finish, so two sweeps of the same runs store them in different
    orders; the summary (means, bootstrap CIs) and the tests must be the same, digit for digit."""
    rng = np.random.default_rng(5)
    times = rng.integers(50, 10_000, size=30)
    dists = rng.random(30) * 300.0  # floats whose sums round by order
    recs = [record("random-walk", "2x5", 10, 2 + i, int(t), connected=t < 9_000, distance=float(d))
            for i, (t, d) in enumerate(zip(times, dists, strict=True))]
    recs += [record("home-route", "2x5", 10, 2 + i, int(t) // 2, distance=float(d) / 3.0)
             for i, (t, d) in enumerate(zip(times, dists, strict=True))]
    shuffled = [recs[i] for i in rng.permutation(len(recs))]
    assert shuffled != recs
    a = write_report(recs, tmp_path / "a", plots=False)
    b = write_report(shuffled, tmp_path / "b", plots=False)
    assert a.summary_csv.read_text() == b.summary_csv.read_text()
    assert a.welch_csv.read_text() == b.welch_csv.read_text()
    assert (tmp_path / "a" / "mannwhitney.csv").read_text() == (tmp_path / "b" / "mannwhitney.csv").read_text()
    assert a.text == b.text
