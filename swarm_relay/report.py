"""Statistics and plots of sweep results, laid out like the paper and side by side with the reference.

For every variant in the results (a fidelity mode and code version) and every configuration (arena, group size):

* a table per configuration: per controller the runs, success rate, time to full connectivity (median, quartiles,
  mean; failed runs count as ``max_cycles``, censored, as in the paper), distance travelled and collisions, next to
  the reference's median [Q1, Q3] and success (docs/task.md §6), and the bounds (minimum relays, kinematic
  time floor);
* Welch two-sample t-tests (``scipy.stats.ttest_ind(equal_var=False)``) between every pair of controllers, on time
  to connectivity and on distance, as the paper did for odNEAT vs pre-programmed;
* each median with a 95 % bootstrap confidence interval (``scipy.stats.bootstrap``, percentile, seeded), and a
  Mann-Whitney U test of our runs against the reference's own runs per cell (shipped, ``reference_runs``);
* one paper-layout table of all cells, ours vs reference, with the ratio of medians and a fidelity verdict (median
  within a factor 1.5 of the reference; the faster of each controller pair the same as in the reference);
* box plots of time and distance per arena, controllers side by side per group size (PNG and SVG, matplotlib Agg),
  with the reference's own runs as a hatched box beside ours.

Quartiles use linear interpolation between order statistics (numpy's default, R's type 7).
Files written by :func:`write_report`: ``report.md``, ``summary.csv``, ``welch.csv``, ``mannwhitney.csv``,
``time_<arena>.png|svg``,
``distance_<arena>.png|svg``.
"""

from __future__ import annotations

import csv
import itertools
import math
import os
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swarm_relay_env import ARENAS, make_config

from .reference import CONTROLLER_LABELS, PAPER_WELCH_P, ReferenceCell, reference_cell, reference_runs
from .results import load_many

__all__ = [
    "CI_LEVEL",
    "FIDELITY_FACTOR",
    "CellSummary",
    "MannWhitneyResult",
    "WelchResult",
    "bounds",
    "fidelity_rows",
    "median_ci",
    "reference_tests",
    "render_markdown",
    "summarise",
    "welch_tests",
    "write_report",
]

#: A cell's median is "close to the reference" when within this factor of it.
FIDELITY_FACTOR = 1.5
#: Confidence level of the bootstrap intervals of medians.
CI_LEVEL = 0.95
#: Bootstrap resamples per interval (percentile method; the resampling is seeded, so a report is reproducible).
CI_RESAMPLES = 4000
_CONTROLLER_ORDER = ("random-walk", "home-route", "odneat", "wall-chain", "ppo")


def _controller_sort_key(name: str) -> tuple[int, str]:
    return (_CONTROLLER_ORDER.index(name) if name in _CONTROLLER_ORDER else len(_CONTROLLER_ORDER), name)


def _label(name: str) -> str:
    return CONTROLLER_LABELS.get(name, name)


@dataclass(frozen=True)
class CellSummary:
    """Statistics of one (variant, arena, robots, controller) cell."""

    variant: str
    arena: str
    n_robots: int
    controller: str
    runs: int
    connected: int
    time_median: float
    time_q1: float
    time_q3: float
    time_mean: float
    time_sd: float
    distance_median: float
    distance_q1: float
    distance_q3: float
    distance_mean: float
    collisions_mean: float
    max_cycles: int
    time_median_lo: float = math.nan
    """Lower end of the 95 % bootstrap confidence interval of the time median."""
    time_median_hi: float = math.nan
    """Upper end of that interval."""

    @property
    def success_rate(self) -> float:
        return self.connected / self.runs if self.runs else math.nan

    @property
    def reference(self) -> ReferenceCell | None:
        return reference_cell(self.arena, self.n_robots, self.controller)


@dataclass(frozen=True)
class WelchResult:
    """Welch's two-sample t-test between controllers ``a`` and ``b`` of one configuration, on one metric."""

    variant: str
    arena: str
    n_robots: int
    metric: str
    a: str
    b: str
    n_a: int
    n_b: int
    mean_a: float
    mean_b: float
    t: float
    df: float
    p: float


@dataclass(frozen=True)
class MannWhitneyResult:
    """Mann-Whitney U test (two-sided) of our runs of one cell against the reference's runs of that cell, on
    time to connectivity; beside it both medians with their bootstrap intervals."""

    variant: str
    arena: str
    n_robots: int
    controller: str
    n_ours: int
    n_reference: int
    median_ours: float
    median_ours_lo: float
    median_ours_hi: float
    median_reference: float
    median_reference_lo: float
    median_reference_hi: float
    u: float
    p: float


def median_ci(x: Sequence[float] | np.ndarray, *, level: float = CI_LEVEL, resamples: int = CI_RESAMPLES,
              seed: int = 0) -> tuple[float, float]:
    """Percentile-bootstrap confidence interval of the median of ``x`` (``scipy.stats.bootstrap``, seeded).

    Censored runs count as their budget, as everywhere in the report; a sample whose values are all equal has the
    interval (v, v); fewer than 2 values give (NaN, NaN).
    """
    from scipy import stats

    a = np.asarray(x, dtype=np.float64)
    if a.size < 2:
        return math.nan, math.nan
    if np.all(a == a[0]):
        return float(a[0]), float(a[0])
    rng = np.random.default_rng(seed)
    kwargs: dict[str, Any] = {"rng": rng} if "rng" in _bootstrap_params() else {"random_state": rng}
    res = stats.bootstrap((a,), np.median, confidence_level=level, n_resamples=resamples, method="percentile",
                          vectorized=True, axis=-1, **kwargs)
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def _bootstrap_params() -> frozenset[str]:
    import inspect

    from scipy import stats

    return frozenset(inspect.signature(stats.bootstrap).parameters)


def reference_tests(records: Sequence[Mapping[str, Any]]) -> list[MannWhitneyResult]:
    """Per cell with reference runs: Mann-Whitney U of our times against the reference's (two-sided)."""
    from scipy import stats

    out = []
    for (variant, arena, n, controller), rs in _group(records).items():
        ref = reference_runs(arena, n, controller)
        if ref is None:
            continue
        t = np.array([r["time_to_connectivity"] for r in rs], dtype=np.float64)
        u = p = math.nan
        if len(t) >= 1 and not (np.all(t == t[0]) and np.all(ref == t[0])):
            res = stats.mannwhitneyu(t, ref, alternative="two-sided")
            u, p = float(res.statistic), float(res.pvalue)
        elif len(t) >= 1:
            u, p = len(t) * len(ref) / 2.0, 1.0  # both samples one and the same value
        lo, hi = median_ci(t)
        rlo, rhi = median_ci(ref)
        out.append(MannWhitneyResult(variant, arena, n, controller, len(t), len(ref), float(np.median(t)), lo, hi,
                                     float(np.median(ref)), rlo, rhi, u, p))
    return out


def bounds(arena: str, n_robots: int) -> tuple[int, int]:
    """(minimum relays, kinematic floor in steps) of a configuration, from the env's config (an arena preset, or a
    scenario's arena named ``WxH`` in metres)."""
    if arena in ARENAS:
        cfg = make_config(arena=arena, n_robots=n_robots)
    else:
        w, _, h = arena.partition("x")
        cfg = make_config(arena_width_m=float(w), arena_height_m=float(h), n_robots=n_robots)
    return cfg.min_relays, cfg.kinematic_floor_steps


def _env_v(r: Mapping[str, Any]) -> str:
    return r.get("env_version") or r["code_version"]


def _controller_key(r: Mapping[str, Any]) -> str:
    """The controller's name, with its options where it had any (so differently configured runs stay apart)."""
    opts = r.get("controller_options") or {}
    if not opts:
        return r["controller"]
    return f"{r['controller']}({', '.join(f'{k}={v}' for k, v in sorted(opts.items()))})"


def _variant_labels(records: Sequence[Mapping[str, Any]]) -> dict[tuple[str, str], str]:
    """A readable name per (fidelity, env version): the fidelity name, plus the version where a name has several."""
    pairs = sorted({(r["fidelity"], _env_v(r)) for r in records})
    by_fid: dict[str, list[str]] = {}
    for fid, ver in pairs:
        by_fid.setdefault(fid, []).append(ver)
    scen: dict[tuple[str, str], set[str]] = {}
    for r in records:
        scen.setdefault((r["fidelity"], _env_v(r)), set()).add(r.get("scenario") or "")
    out = {}
    for fid, ver in pairs:
        label = fid if len(by_fid[fid]) == 1 else f"{fid} @ {ver}"
        names = sorted(n for n in scen[(fid, ver)] if n)
        out[(fid, ver)] = f"{label} (scenario {', '.join(names)})" if names else label
    return out


def _run_order(r: Mapping[str, Any]) -> tuple[int, int]:
    """A cell's records in run order: a sweep's workers append them in the order they finish, and the means'
    rounding and the bootstrap's resamples depend on the order (the report of one set of runs must not)."""
    return int(r.get("run", -1)), int(r.get("seed", -1))


def _group(records: Sequence[Mapping[str, Any]]) -> dict[tuple[str, str, int, str], list[Mapping[str, Any]]]:
    """The records of each cell (variant, arena, robots, controller), cells in report order, runs in run order."""
    labels = _variant_labels(records)
    groups: dict[tuple[str, str, int, str], list[Mapping[str, Any]]] = {}
    for r in records:
        key = (labels[(r["fidelity"], _env_v(r))], r["arena"], int(r["n_robots"]), _controller_key(r))
        groups.setdefault(key, []).append(r)
    for rs in groups.values():
        rs.sort(key=_run_order)
    return dict(sorted(groups.items(), key=lambda kv: (kv[0][0], kv[0][1], kv[0][2], _controller_sort_key(kv[0][3]))))


def summarise(records: Sequence[Mapping[str, Any]]) -> list[CellSummary]:
    """One :class:`CellSummary` per (variant, arena, robots, controller), in report order."""
    out = []
    for (variant, arena, n, controller), rs in _group(records).items():
        t = np.array([r["time_to_connectivity"] for r in rs], dtype=np.float64)
        d = np.array([r["distance_m"] for r in rs], dtype=np.float64)
        c = np.array([r["collisions"] for r in rs], dtype=np.float64)
        tq1, tmed, tq3 = np.percentile(t, [25, 50, 75])
        dq1, dmed, dq3 = np.percentile(d, [25, 50, 75])
        lo, hi = median_ci(t)
        out.append(CellSummary(
            variant=variant, arena=arena, n_robots=n, controller=controller, runs=len(rs),
            connected=sum(bool(r["connected"]) for r in rs),
            time_median=float(tmed), time_q1=float(tq1), time_q3=float(tq3), time_mean=float(t.mean()),
            time_sd=float(t.std(ddof=1)) if len(t) > 1 else math.nan,
            distance_median=float(dmed), distance_q1=float(dq1), distance_q3=float(dq3),
            distance_mean=float(d.mean()), collisions_mean=float(c.mean()),
            max_cycles=max(int(r["max_cycles"]) for r in rs), time_median_lo=lo, time_median_hi=hi,
        ))
    return out


def welch_tests(records: Sequence[Mapping[str, Any]]) -> list[WelchResult]:
    """Welch's t-test for every pair of controllers in each configuration, on time and on distance.

    A pair where either sample has fewer than 2 runs, or both have zero variance, gets t = p = NaN.
    """
    from scipy import stats

    by_conf: dict[tuple[str, str, int], dict[str, list[Mapping[str, Any]]]] = {}
    for (variant, arena, n, controller), rs in _group(records).items():
        by_conf.setdefault((variant, arena, n), {})[controller] = rs
    out = []
    for (variant, arena, n), per in by_conf.items():
        for a, b in itertools.combinations(sorted(per, key=_controller_sort_key), 2):
            for metric, field_name in (("time", "time_to_connectivity"), ("distance", "distance_m")):
                xa = np.array([r[field_name] for r in per[a]], dtype=np.float64)
                xb = np.array([r[field_name] for r in per[b]], dtype=np.float64)
                t = df = p = math.nan
                if len(xa) >= 2 and len(xb) >= 2:
                    va, vb = xa.var(ddof=1) / len(xa), xb.var(ddof=1) / len(xb)
                    if va + vb > 0:
                        with warnings.catch_warnings():
                            # scipy warns of "precision loss" when one sample is constant (e.g. every run
                            # censored at 10,000); the statistic is still exact then
                            warnings.simplefilter("ignore", RuntimeWarning)
                            res = stats.ttest_ind(xa, xb, equal_var=False)
                        t, p = float(res.statistic), float(res.pvalue)
                        df = float((va + vb) ** 2 / (va**2 / (len(xa) - 1) + vb**2 / (len(xb) - 1)))
                out.append(WelchResult(variant, arena, n, metric, a, b, len(xa), len(xb), float(xa.mean()),
                                       float(xb.mean()), t, df, p))
    return out


# ------------------------------------------------------------------------------------------------ formatting
def _f(x: float, digits: int = 0) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{x:.{digits}f}"


def _p(p: float) -> str:
    if math.isnan(p):
        return "-"
    return f"{p:.4g}"


def _mqq(median: float, q1: float, q3: float, digits: int = 0) -> str:
    return f"{_f(median, digits)} [{_f(q1, digits)}, {_f(q3, digits)}]"


def fidelity_rows(summaries: Sequence[CellSummary]) -> list[dict[str, Any]]:
    """Per cell with a reference: ours vs reference medians, their ratio, and whether it is within the factor."""
    rows = []
    for s in summaries:
        ref = s.reference
        if ref is None:
            continue
        ratio = s.time_median / ref.median if ref.median > 0 else math.nan
        rows.append({
            "variant": s.variant, "arena": s.arena, "n_robots": s.n_robots, "controller": s.controller,
            "ours": s, "reference": ref, "ratio": ratio,
            "within": (1.0 / FIDELITY_FACTOR) <= ratio <= FIDELITY_FACTOR,
        })
    return rows


def _ordering_checks(summaries: Sequence[CellSummary]) -> list[tuple[str, str, int, str, str, bool | None]]:
    """Per configuration and controller pair: does the faster (lower median) controller match the reference?"""
    by_conf: dict[tuple[str, str, int], dict[str, CellSummary]] = {}
    for s in summaries:
        by_conf.setdefault((s.variant, s.arena, s.n_robots), {})[s.controller] = s
    out = []
    for (variant, arena, n), per in by_conf.items():
        for a, b in itertools.combinations(sorted(per, key=_controller_sort_key), 2):
            ra, rb = per[a].reference, per[b].reference
            if ra is None or rb is None:
                continue
            ours = np.sign(per[a].time_median - per[b].time_median)
            ref = np.sign(ra.median - rb.median)
            same: bool | None = None if ref == 0 else bool(ours == ref)
            out.append((variant, arena, n, a, b, same))
    return out


def render_markdown(records: Sequence[Mapping[str, Any]], *, sources: Sequence[str] = (),
                    figures: Sequence[str] = ()) -> str:
    """The whole report as markdown."""
    summaries = summarise(records)
    tests = welch_tests(records)
    mw = reference_tests(records)
    lines: list[str] = ["# swarm-relay experiment report", ""]
    if sources:
        lines.append("Results: " + ", ".join(f"`{s}`" for s in sources) + f" ({len(records)} runs).")
        lines.append("")
    lines += [
        ("Time to full connectivity is in control steps (0.1 s); a run that never connects counts as its step "
         "budget (censored, as in the paper), so read medians together with the success rate. Quartiles: linear "
         "interpolation (numpy default). Medians come with 95 % percentile-bootstrap confidence intervals "
         f"({CI_RESAMPLES} resamples, seeded). Reference: the paper's own simulator re-run, every run shipped "
         "with the package (`swarm_relay/data/reference_runs.csv`): 30 runs per cell for random walk and "
         "pre-programmed (seeded, bit-exact with the paper), 60-200 pooled runs per cell for its unseeded odNEAT; "
         "its statistics are computed from those runs exactly as ours."),
        "",
    ]
    variants = sorted({s.variant for s in summaries})
    for variant in variants:
        vs = [s for s in summaries if s.variant == variant]
        labels = _variant_labels(records)
        versions = sorted({_env_v(r) for r in records if labels[(r["fidelity"], _env_v(r))] == variant})
        lines += [f"## Fidelity mode `{variant}`", "", f"Env version: {', '.join(versions)}.", ""]
        lines += _paper_table(vs)
        lines += _fidelity_summary(vs, [m for m in mw if m.variant == variant])
        lines += _paper_welch_table([t for t in tests if t.variant == variant])
        for (arena, n), cells in itertools.groupby(vs, key=lambda s: (s.arena, s.n_robots)):
            cells = list(cells)
            relays, floor = bounds(arena, n)
            lines += [f"### {arena}, {n} robots", "",
                      (f"Bounds: at least {relays} relays for a 1 m range; kinematic floor {floor} steps "
                       "(the farthest relay covers D - 1 m at 0.2 m/s)."), ""]
            lines += [("| controller | runs | success | time median [Q1, Q3] | time mean | reference median [Q1, Q3] "
                       "| reference success | distance median [Q1, Q3] (m) | distance mean (m) | collisions mean |"),
                      "|---|---|---|---|---|---|---|---|---|---|"]
            for s in cells:
                ref = s.reference
                ref_t = _mqq(ref.median, ref.q1, ref.q3) if ref else "-"
                ref_s = f"{ref.connected}/{ref.runs}" if ref else "-"
                lines.append(
                    f"| {_label(s.controller)} | {s.runs} | {s.connected}/{s.runs} ({100 * s.success_rate:.0f} %) | "
                    f"{_mqq(s.time_median, s.time_q1, s.time_q3)} | {_f(s.time_mean)} | {ref_t} | {ref_s} | "
                    f"{_mqq(s.distance_median, s.distance_q1, s.distance_q3, 1)} | {_f(s.distance_mean, 1)} | "
                    f"{_f(s.collisions_mean, 1)} |")
            lines.append("")
            lines += _maintenance_table(records, variant, arena, n)
            conf_tests = [t for t in tests if (t.variant, t.arena, t.n_robots) == (variant, arena, n)]
            if conf_tests:
                lines += ["Welch two-sample t-tests:", "",
                          "| metric | A | B | mean A | mean B | t | df | p |", "|---|---|---|---|---|---|---|---|"]
                for t in conf_tests:
                    digits = 0 if t.metric == "time" else 1
                    lines.append(f"| {t.metric} | {_label(t.a)} | {_label(t.b)} | {_f(t.mean_a, digits)} | "
                                 f"{_f(t.mean_b, digits)} | {_f(t.t, 3)} | {_f(t.df, 1)} | {_p(t.p)} |")
                lines.append("")
    if figures:
        lines += ["## Figures", ""] + [f"![{Path(f).stem}]({f})" for f in figures] + [""]
    return "\n".join(lines)


def _mean_of(rs: Sequence[Mapping[str, Any]], key: str) -> float:
    """Mean of a maintenance metric over the runs that have it (nan: none)."""
    xs = [r["maintenance"][key] for r in rs if r["maintenance"].get(key) is not None]
    return float(np.mean(xs)) if xs else math.nan


def _maintenance_table(records: Sequence[Mapping[str, Any]], variant: str, arena: str, n: int) -> list[str]:
    """The maintenance metrics of a configuration's runs that tracked them (swarm_relay_env.maintenance), one row
    per controller: means over the runs that connected (connected fraction, disconnections, ...)."""
    labels = _variant_labels(records)
    rs = [r for r in records if r.get("maintenance") and labels[(r["fidelity"], _env_v(r))] == variant
          and r["arena"] == arena and int(r["n_robots"]) == n]
    if not rs:
        return []
    rs.sort(key=_run_order)
    lines = [("Maintenance (means over the runs that connected; the chain's measures are sampled, see "
              "`swarm_relay_env.maintenance`):"), "",
             ("| controller | runs connected | connected after first (%) | disconnections | mean break (steps) "
              "| fault events (broke chain) | mean repair (steps) | unrepaired | relays in use (min) | Fiedler mean "
              "| Fiedler min | cut vertices |"),
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    by_c: dict[str, list[Mapping[str, Any]]] = {}
    for r in rs:
        by_c.setdefault(_controller_key(r), []).append(r)
    for c in sorted(by_c, key=_controller_sort_key):
        runs = by_c[c]
        ok = [r for r in runs if r["maintenance"]["first_connection_step"] is not None]
        k_min = runs[0]["maintenance"]["min_relays"]
        if not ok:
            lines.append(f"| {_label(c)} | 0/{len(runs)} | - | - | - | - | - | - | - ({k_min}) | - | - | - |")
            continue

        def tot(key: str, rows: Sequence[Mapping[str, Any]] = ok) -> int:
            return sum(int(r["maintenance"].get(key) or 0) for r in rows)

        lines.append(
            f"| {_label(c)} | {len(ok)}/{len(runs)} | {_f(100 * _mean_of(ok, 'connected_fraction'), 1)} | "
            f"{_f(_mean_of(ok, 'disconnections'), 1)} | {_f(_mean_of(ok, 'mean_disconnection_steps'), 1)} | "
            f"{tot('failures')} ({tot('breaking_failures')}) | {_f(_mean_of(ok, 'mean_repair_steps'), 1)} | "
            f"{tot('unrepaired_failures')} | {_f(_mean_of(ok, 'relays_in_use_mean'), 1)} ({k_min}) | "
            f"{_f(_mean_of(ok, 'fiedler_mean'), 4)} | {_f(_mean_of(ok, 'fiedler_min'), 4)} | "
            f"{_f(_mean_of(ok, 'cut_vertices_mean'), 1)} |")
    return [*lines, ""]


def _mci(median: float, lo: float, hi: float) -> str:
    """``median (lo-hi)``: a median and its confidence interval."""
    return f"{_f(median)} ({_f(lo)}-{_f(hi)})"


def _ref_ci(arena: str, n: int, controller: str) -> tuple[float, float]:
    runs = reference_runs(arena, n, controller)
    return median_ci(runs) if runs is not None else (math.nan, math.nan)


def _paper_table(vs: Sequence[CellSummary]) -> list[str]:
    controllers = sorted({s.controller for s in vs}, key=_controller_sort_key)
    head = "| arena | robots | " + " | ".join(
        f"{_label(c)}: ours | {_label(c)}: reference" for c in controllers) + " |"
    lines = ["### All cells: time to full connectivity, median (95 % CI), connected runs", "", head,
             "|---|---|" + "---|---|" * len(controllers)]
    cells = {(s.arena, s.n_robots, s.controller): s for s in vs}
    for arena, n in sorted({(s.arena, s.n_robots) for s in vs}):
        row = [arena, str(n)]
        for c in controllers:
            s = cells.get((arena, n, c))
            ours = f"{_mci(s.time_median, s.time_median_lo, s.time_median_hi)}, {s.connected}/{s.runs}" if s else "-"
            ref = reference_cell(arena, n, c)
            ref_s = f"{_mci(ref.median, *_ref_ci(arena, n, c))}, {ref.connected}/{ref.runs}" if ref else "-"
            row += [ours, ref_s]
        lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    return lines


def _paper_welch_table(tests: Sequence[WelchResult]) -> list[str]:
    """The paper's statistic: Welch's t-test odNEAT vs pre-programmed on time, per configuration, beside the
    paper's p-values (given for 20 robots; 'not significant' at 10 and 15)."""
    rows = [t for t in tests if t.metric == "time" and {t.a, t.b} == {"home-route", "odneat"}]
    if not rows:
        return []
    lines = ["odNEAT vs pre-programmed, Welch two-sample t-test on time to connectivity (the paper's test):", "",
             "| arena | robots | mean odNEAT | mean pre-programmed | t (odNEAT - pre-programmed) | p ours | p paper |",
             "|---|---|---|---|---|---|---|"]
    for t in sorted(rows, key=lambda t: (t.arena, t.n_robots)):
        sign = 1.0 if t.a == "odneat" else -1.0
        m_od, m_pp = (t.mean_a, t.mean_b) if t.a == "odneat" else (t.mean_b, t.mean_a)
        paper = PAPER_WELCH_P.get((t.arena, t.n_robots))
        paper_s = _p(paper) if paper is not None else "> 0.05 (not significant)"
        lines.append(f"| {t.arena} | {t.n_robots} | {_f(m_od)} | {_f(m_pp)} | {_f(sign * t.t + 0.0, 3)} | {_p(t.p)} | "
                     f"{paper_s} |")
    lines.append("")
    return lines


def _fidelity_summary(vs: Sequence[CellSummary], mw: Sequence[MannWhitneyResult] = ()) -> list[str]:
    rows = fidelity_rows(vs)
    if not rows:
        return []
    tests = {(m.arena, m.n_robots, m.controller): m for m in mw}
    lines = [(f"Ratio of medians ours / reference (goal: within a factor {FIDELITY_FACTOR:g}); medians with 95 % "
              "bootstrap intervals; Mann-Whitney U test of our runs against the reference's runs (two-sided; "
              "p < 0.05: the distributions differ):"), "",
             "| arena | robots | controller | ours | reference | ratio | within | Mann-Whitney p |",
             "|---|---|---|---|---|---|---|---|"]
    n_differ = 0
    for r in rows:
        s, ref = r["ours"], r["reference"]
        m = tests.get((r["arena"], r["n_robots"], r["controller"]))
        ref_txt = _mci(m.median_reference, m.median_reference_lo, m.median_reference_hi) if m else _f(ref.median)
        p_txt = _p(m.p) if m else "-"
        if m is not None and m.p < 0.05:
            n_differ += 1
        lines.append(f"| {r['arena']} | {r['n_robots']} | {_label(r['controller'])} | "
                     f"{_mci(s.time_median, s.time_median_lo, s.time_median_hi)} | {ref_txt} | {r['ratio']:.2f} | "
                     f"{'yes' if r['within'] else '**no**'} | {p_txt} |")
    n_ok = sum(r["within"] for r in rows)
    lines += ["", f"{n_ok} of {len(rows)} cells within a factor {FIDELITY_FACTOR:g} of the reference median."]
    if tests:
        lines.append(f"Mann-Whitney: our runs differ from the reference's (p < 0.05) in {n_differ} of "
                     f"{len(tests)} cells.")
    checks = _ordering_checks(vs)
    if checks:
        decided = [c for c in checks if c[5] is not None]
        same = sum(bool(c[5]) for c in decided)
        differ = [f"{a} N={n} ({_label(x)} vs {_label(y)})" for _, a, n, x, y, s in decided if not s]
        lines.append(f"Faster controller per configuration as in the reference: {same} of {len(decided)}"
                     + (f"; differs in {', '.join(differ)}." if differ else "."))
    lines.append("")
    return lines


# ------------------------------------------------------------------------------------------------ CSV
def _write_csv(path: Path, rows: Iterable[Mapping[str, Any]], fields: Sequence[str]) -> None:
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(fields), lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in fields})


def _summary_rows(summaries: Sequence[CellSummary]) -> list[dict[str, Any]]:
    rows = []
    for s in summaries:
        row = asdict(s)
        row["success_rate"] = s.success_rate
        ref = s.reference
        row.update({"ref_median": ref.median if ref else "", "ref_q1": ref.q1 if ref else "",
                    "ref_q3": ref.q3 if ref else "", "ref_connected": ref.connected if ref else "",
                    "ref_runs": ref.runs if ref else ""})
        relays, floor = bounds(s.arena, s.n_robots)
        row.update({"min_relays": relays, "kinematic_floor_steps": floor})
        rows.append(row)
    return rows


# ------------------------------------------------------------------------------------------------ plots
def _box_plots(records: Sequence[Mapping[str, Any]], out_dir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    labels = _variant_labels(records)
    variants = sorted(set(labels.values()))
    files: list[Path] = []
    colours = {"random-walk": "#8c8c8c", "home-route": "#4c72b0", "odneat": "#dd8452", "wall-chain": "#8172b3",
               "ppo": "#55a868"}
    groups = _group(records)
    for variant in variants:
        suffix = "" if len(variants) == 1 else "_" + "".join(ch if ch.isalnum() else "-" for ch in variant)
        for arena in sorted({k[1] for k in groups if k[0] == variant}):
            keys = [k for k in groups if k[0] == variant and k[1] == arena]
            sizes = sorted({k[2] for k in keys})
            controllers = sorted({k[3] for k in keys}, key=_controller_sort_key)
            width = 0.8 / len(controllers)
            for metric, field_name, ylabel in (("time", "time_to_connectivity", "time to full connectivity (steps)"),
                                               ("distance", "distance_m", "total distance travelled (m)")):
                fig, ax = plt.subplots(figsize=(3.4 + 1.4 * len(sizes) * max(1, len(controllers) / 2), 4.0))
                handles = []
                ref_handle = None
                for ci, c in enumerate(controllers):
                    centre = [si + (ci - (len(controllers) - 1) / 2) * width for si in range(len(sizes))]
                    # on the time plot, the reference's own runs of the cell as a hatched box to the right of ours
                    refs = {si: reference_runs(arena, n, c) if metric == "time" else None
                            for si, n in enumerate(sizes)}
                    with_ref = any(r is not None and groups.get((variant, arena, sizes[si], c))
                                   for si, r in refs.items())
                    box_w = width * (0.42 if with_ref else 0.85)
                    shift = width * 0.22 if with_ref else 0.0
                    data, pos, ref_data, ref_pos = [], [], [], []
                    for si, n in enumerate(sizes):
                        rs = groups.get((variant, arena, n, c))
                        if rs:
                            data.append([r[field_name] for r in rs])
                            pos.append(centre[si] - shift)
                            if refs[si] is not None:
                                ref_data.append(refs[si])
                                ref_pos.append(centre[si] + shift)
                    if not data:
                        continue
                    bp = ax.boxplot(data, positions=pos, widths=box_w, patch_artist=True,
                                    medianprops={"color": "black"}, flierprops={"markersize": 3})
                    for box in bp["boxes"]:
                        box.set_facecolor(colours.get(c, "#cccccc"))
                    handles.append((bp["boxes"][0], _label(c)))
                    if ref_data:
                        rp = ax.boxplot(ref_data, positions=ref_pos, widths=box_w, patch_artist=True,
                                        medianprops={"color": "black"}, flierprops={"markersize": 2})
                        for box in rp["boxes"]:
                            box.set_facecolor("white")
                            box.set_edgecolor(colours.get(c, "#666666"))
                            box.set_hatch("////")
                        ref_handle = rp["boxes"][0]
                ax.set_xticks(range(len(sizes)), [f"{n} robots" for n in sizes])
                ax.set_ylabel(ylabel)
                ax.set_title(f"{arena} arena: {metric}" + (f" ({variant})" if len(variants) > 1 else ""))
                ax.grid(axis="y", alpha=0.3)
                if ref_handle is not None:
                    from matplotlib.patches import Patch

                    handles.append((Patch(facecolor="white", edgecolor="#444444", hatch="////"),
                                    "reference (hatched)"))
                if handles:
                    ax.legend([h for h, _ in handles], [lbl for _, lbl in handles], fontsize=8, loc="upper left",
                              bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)  # beside the axes, never over a box
                fig.tight_layout()
                for ext in ("png", "svg"):
                    path = out_dir / f"{metric}_{arena}{suffix}.{ext}"
                    fig.savefig(path, dpi=120, metadata={"Date": None} if ext == "svg" else None)
                    files.append(path)
                plt.close(fig)
    return files


# ------------------------------------------------------------------------------------------------ entry point
@dataclass
class ReportFiles:
    markdown: Path
    summary_csv: Path
    welch_csv: Path
    figures: list[Path]
    text: str


def write_report(results: Sequence[str | os.PathLike[str]] | Sequence[Mapping[str, Any]], out_dir: str | os.PathLike[str],
                 *, plots: bool = True) -> ReportFiles:
    """Write the report of results files (or already loaded records) into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if results and all(isinstance(r, (str, os.PathLike)) for r in results):
        sources = [str(r) for r in results]
        records = load_many(results)  # type: ignore[arg-type]
    else:
        sources = []
        records = list(results)  # type: ignore[arg-type]
    if not records:
        raise ValueError("no runs to report: the results hold no records" + (f" ({', '.join(sources)})" if sources else ""))
    figures = _box_plots(records, out) if plots else []
    rel = [f.name for f in figures if f.suffix == ".png"]
    text = render_markdown(records, sources=sources, figures=rel)
    md = out / "report.md"
    md.write_text(text)
    summaries = summarise(records)
    s_rows = _summary_rows(summaries)
    summary_csv = out / "summary.csv"
    _write_csv(summary_csv, s_rows, list(s_rows[0]))
    welch_csv = out / "welch.csv"
    _write_csv(welch_csv, [asdict(t) for t in welch_tests(records)], [f for f in WelchResult.__dataclass_fields__])
    mw_csv = out / "mannwhitney.csv"
    _write_csv(mw_csv, [asdict(t) for t in reference_tests(records)],
               [f for f in MannWhitneyResult.__dataclass_fields__])
    return ReportFiles(md, summary_csv, welch_csv, figures, text)
