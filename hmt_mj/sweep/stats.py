"""The analyses of a sweep table: the ``[[analysis]]`` tables of its spec.

* ``kind = "threshold-search"``: per value of ``by``, the smallest grid value of ``search``
  whose ``metric`` is ``>= at_least`` (or ``<= at_most``); optional ``compare`` (a metric, its
  mean over the group) and ``tolerance`` (``|found − compare| <= tolerance``), ``plot`` (a PNG
  path, relative to the table's folder).
* ``kind = "share"``: per value of ``by`` (a path or a list of paths, optional), the share of
  ok runs whose ``metric`` is ``< below`` (or ``> above``), with its 95 % Wilson score interval
  (:func:`scipy.stats.binomtest`); ``plot`` (a PNG path): the metric's distribution in each
  group (empirical CDF) with the threshold.
* ``kind = "best"``: the candidates are the ``by`` points of the grid (the constants being
  tuned); each one's ``metric`` is aggregated over its runs by ``stat`` (``min``, ``max``,
  ``mean``, ``median``: with ``[random]``, the same rigs for every candidate), and the
  candidates are ranked by it (``maximize``/``minimize``); ``then`` (a cost metric: the
  smaller its mean, the better) breaks ties within 1e-3 of the best. A candidate with a
  failed run ranks last (its aggregate is NaN: a tuning that breaks a rig is not a tuning).
  With ``neighbours = true`` a candidate is scored by the worst aggregate of itself and its
  grid neighbours (one grid step along one ``by`` path): a constant on a plateau beats one on
  a ridge beside a cliff, since the rig it will meet is not one it was tuned on.

``hmt-mj sweep`` prints them and writes ``FILE.analysis.json``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from hmt_mj.sweep.runner import STATUS_OK
from hmt_mj.sweep.spec import Analysis, SweepSpec

__all__ = ["analyse", "wilson"]


def wilson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of a binomial share ``k/n`` (NaN, NaN when ``n == 0``)."""
    if n == 0:
        return math.nan, math.nan
    ci = stats.binomtest(k, n).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


def _groups(rows: Sequence[Mapping[str, Any]], by: Sequence[str]) -> dict[tuple[Any, ...],
                                                                          list[Mapping[str, Any]]]:
    g: dict[tuple[Any, ...], list[Mapping[str, Any]]] = {}
    for r in rows:
        g.setdefault(tuple(r[b] for b in by), []).append(r)
    return g


def analyse(spec: SweepSpec, table: Any, *, out_dir: str | Path | None = None
            ) -> list[dict[str, Any]]:
    """Run the spec's ``[[analysis]]`` tables on a sweep table.

    Parameters
    ----------
    spec
        The sweep.
    table
        Its table (:func:`hmt_mj.sweep.store.read_table`), or a list of row dicts.
    out_dir
        Where plots go (default: the current folder).

    Returns
    -------
    list of dict
        Per analysis: ``{"name", "kind", "definition", "rows": [...], "plot": path or None}``.
        A threshold-search row: the ``by`` values, ``found`` (the smallest passing ``search``
        value, NaN if none passes), ``monotone`` (every larger grid value passes too),
        ``compare`` (mean of that metric over the group), ``difference`` = found − compare,
        ``within_tolerance``. A share row: the ``by`` values, ``n`` (ok runs), ``n_event``,
        ``share``, ``ci95_low``, ``ci95_high``, ``n_error`` (failed runs, not counted). A best
        row (best first): the ``by`` values, ``n``, ``n_error``, ``"STAT METRIC"``, ``"mean
        THEN"``, ``rank``.
    """
    rows = table if isinstance(table, list) else table.to_pylist()
    results = []
    for a in spec.analyses:
        groups = _groups(rows, a.by)
        res_rows: list[dict[str, Any]] = []
        plot = None
        if a.kind == "best":
            definition, res_rows = _best(a, groups)
        elif a.kind == "share":
            op = "<" if a.sense == "below" else ">"
            definition = f"share of ok runs with {a.metric} {op} {a.threshold:g}"
            for key, grp in groups.items():
                ok = [r for r in grp if r["status"] == STATUS_OK]
                ev = sum(1 for r in ok if (r[a.metric] < a.threshold if a.sense == "below"
                                           else r[a.metric] > a.threshold))
                lo, hi = wilson(ev, len(ok))
                res_rows.append({**dict(zip(a.by, key, strict=True)), "n": len(ok),
                                 "n_event": ev, "share": ev / len(ok) if ok else math.nan,
                                 "ci95_low": lo, "ci95_high": hi,
                                 "n_error": len(grp) - len(ok)})
            if a.plot is not None:
                plot = str(_plot_share(a, groups, res_rows, Path(out_dir or ".") / a.plot))
        else:
            op = ">=" if a.sense == "at_least" else "<="
            definition = (f"smallest {a.search} with {a.metric} {op} {a.threshold:g} "
                          f"(failed runs count as not passing)")

            def passes(r: Mapping[str, Any], a: Analysis = a) -> bool:
                v = r[a.metric]
                return r["status"] == STATUS_OK and (
                    v >= a.threshold if a.sense == "at_least" else v <= a.threshold)

            assert a.search is not None
            for key, grp in groups.items():
                srt = sorted(grp, key=lambda r, s=a.search: r[s])
                ok_idx = [i for i, r in enumerate(srt) if passes(r)]
                found = float(srt[ok_idx[0]][a.search]) if ok_idx else math.nan
                mono = bool(ok_idx) and all(passes(r) for r in srt[ok_idx[0]:])
                row = {**dict(zip(a.by, key, strict=True)), "found": found, "monotone": mono}
                if a.compare is not None:
                    vals = [r[a.compare] for r in grp if r["status"] == STATUS_OK]
                    cmp = float(np.mean(vals)) if vals else math.nan
                    row["compare"] = cmp
                    row["difference"] = found - cmp
                    if a.tolerance is not None:
                        row["within_tolerance"] = bool(abs(found - cmp) <= a.tolerance)
                res_rows.append(row)
            if a.plot is not None:
                plot = str(_plot_search(a, res_rows, Path(out_dir or ".") / a.plot))
        results.append({"name": a.name, "kind": a.kind, "definition": definition,
                        "rows": res_rows, "plot": plot})
    return results


def _neighbourhood(a: Analysis, keys: Sequence[tuple[Any, ...]], score: Sequence[float]
                   ) -> list[float]:
    """Each candidate's signed score replaced by the worst of its own and its neighbours'.

    Neighbours: the candidates one grid step away along one ``by`` path (NaN, a candidate
    with a failed rig, makes its neighbours NaN too).
    """
    values = [sorted({k[i] for k in keys}) for i in range(len(a.by))]
    where = {tuple(vals.index(v) for vals, v in zip(values, key, strict=True)): j
             for j, key in enumerate(keys)}
    out = list(score)
    for pos, j in where.items():
        for d in range(len(pos)):
            for step in (-1, 1):
                nb = where.get(pos[:d] + (pos[d] + step,) + pos[d + 1:])
                if nb is None:
                    continue
                if math.isnan(score[nb]) or math.isnan(out[j]):
                    out[j] = math.nan
                else:
                    out[j] = min(out[j], score[nb])
    return out


_STAT = {"min": np.min, "max": np.max, "mean": np.mean, "median": np.median}


def _best(a: Analysis, groups: Mapping[tuple[Any, ...], Sequence[Mapping[str, Any]]]
          ) -> tuple[str, list[dict[str, Any]]]:
    """Rank the candidates of a ``best`` analysis (module docstring); rows best first."""
    sign = 1.0 if a.sense == "maximize" else -1.0
    rows = []
    for key, grp in groups.items():
        failed = sum(1 for r in grp if r["status"] != STATUS_OK)
        vals = np.asarray([r[a.metric] for r in grp], dtype=float)
        agg = math.nan if failed or not len(vals) else float(_STAT[a.stat](vals))
        row = {**dict(zip(a.by, key, strict=True)), "n": len(grp), "n_error": failed,
               f"{a.stat} {a.metric}": agg}
        if a.then is not None:
            t = np.asarray([r[a.then] for r in grp], dtype=float)
            row[f"mean {a.then}"] = math.nan if failed else float(np.mean(t))
        rows.append(row)
    score = [sign * r[f"{a.stat} {a.metric}"] for r in rows]
    if a.neighbours:
        score = _neighbourhood(a, list(groups), score)
        for r, sc in zip(rows, score, strict=True):
            r[f"worst of neighbours {a.stat} {a.metric}"] = sign * sc
    top = max((s for s in score if not math.isnan(s)), default=math.nan)

    def order(i: int) -> tuple[float, float]:
        s = score[i]
        if math.isnan(s):
            return (math.inf, math.inf)
        if a.then is not None and s >= top - 1e-3 * max(1.0, abs(top)):
            return (0.0, rows[i][f"mean {a.then}"])  # tied: the smaller cost decides
        return (1.0, -s)

    ranked = [rows[i] for i in sorted(range(len(rows)), key=order)]
    for k, r in enumerate(ranked):
        r["rank"] = k + 1
    goal = "largest" if a.sense == "maximize" else "smallest"
    goal += " (the worst of the candidate and its grid neighbours)" if a.neighbours else ""
    tie = f", ties (1e-3) by the smallest mean {a.then}" if a.then else ""
    definition = (f"candidates ({', '.join(a.by)}) ranked by the {goal} {a.stat} of "
                  f"{a.metric} over their runs{tie}")
    return definition, ranked


def _pyplot() -> Any:
    """matplotlib.pyplot on the headless Agg backend (imported only when a plot is made)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, ax: Any, path: Path) -> Path:
    """Grid, legend, layout; write ``path`` (its folder made) and close the figure."""
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    _pyplot().close(fig)
    return path


def _plot_share(a: Analysis, groups: Mapping[tuple[Any, ...], Sequence[Mapping[str, Any]]],
                rows: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """Plot a share: the empirical CDF of the metric in each group, the threshold, the shares."""
    plt = _pyplot()
    op = "<" if a.sense == "below" else ">"
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for (key, grp), row in zip(groups.items(), rows, strict=True):
        x = np.sort([r[a.metric] for r in grp if r["status"] == STATUS_OK])
        if not len(x):
            continue
        label = ", ".join(str(k) for k in key) if key else "all runs"
        ax.step(x, np.arange(1, len(x) + 1) / len(x), where="post",
                label=f"{label}: {op} {a.threshold:g} in {100 * row['share']:.1f} % "
                      f"[{100 * row['ci95_low']:.1f}, {100 * row['ci95_high']:.1f}] of {row['n']}")
    ax.axvline(a.threshold, color="k", lw=0.8, ls="--")
    ax.set_xlabel(a.metric)
    ax.set_ylabel("share of runs ≤ x")
    ax.set_title(a.name)
    return _save(fig, ax, path)


def _plot_search(a: Analysis, rows: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """Plot a threshold search: found (markers) and compare (line) against the first ``by``."""
    plt = _pyplot()
    x = [r[a.by[0]] for r in rows] if a.by else list(range(len(rows)))
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    ax.plot(x, [r["found"] for r in rows], "o", label=f"simulated: smallest {a.search} with "
            f"{a.metric} {'≥' if a.sense == 'at_least' else '≤'} {a.threshold:g}")
    if a.compare is not None:
        ax.plot(x, [r["compare"] for r in rows], "-", label=a.compare)
        if a.tolerance is not None:
            c = np.asarray([r["compare"] for r in rows])
            ax.fill_between(x, c - a.tolerance, c + a.tolerance, alpha=0.15,
                            label=f"± {a.tolerance:g}")
    ax.set_xlabel(a.by[0] if a.by else "group")
    ax.set_ylabel(a.search or "")
    ax.set_title(a.name)
    return _save(fig, ax, path)
