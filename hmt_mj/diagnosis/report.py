"""The diagnosis's outputs: calibrated parameters, report, plots and overlay recording.

The calibrated parameter file, the Markdown report with its plots, and the Rerun overlay of
measured, model before and model after.

The algorithm is :mod:`hmt_mj.diagnosis.diagnose`; this module only writes what it found.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import tomli_w

from hmt_mj.diagnosis.diagnose import RULE, Diagnosis, evidence_window_span
from hmt_mj.io.recording import record_run
from hmt_mj.params import Params
from hmt_mj.units import display_unit

__all__ = ["write_params_toml", "write_report"]

def write_params_toml(params: Params, path: str | os.PathLike[str], *,
                      base: Params | None = None, header: str = "") -> Path:
    """Write the values of ``params`` that differ from ``base`` (default: the defaults).

    The file loads with :func:`hmt_mj.params.load_params`; enabled effects are written as
    ``[effects.NAME]`` tables with every value set. ``header`` becomes leading comments.
    """
    ref = base if base is not None else Params()
    doc: dict[str, Any] = {}
    for sec in dataclasses.fields(params):
        if sec.name == "effects":
            continue
        cur, old = getattr(params, sec.name), getattr(ref, sec.name)
        diff = {f.name: _toml_plain(getattr(cur, f.name)) for f in dataclasses.fields(cur)
                if getattr(cur, f.name) != getattr(old, f.name)}
        if diff:
            doc[sec.name] = diff
    if params.effects:
        doc["effects"] = {name: {k: _toml_plain(v) for k, v in tab.items()}
                          for name, tab in sorted(params.effects.items())}
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    comments = "".join(f"# {ln}\n" for ln in header.splitlines())
    out.write_text(comments + tomli_w.dumps(doc), encoding="utf-8")
    return out


def _toml_plain(v: Any) -> Any:
    """A parameter value as TOML can hold it (tuples as arrays)."""
    return list(v) if isinstance(v, tuple) else v


def _step_table(d: Diagnosis) -> list[dict[str, Any]]:
    """Per run and channel: the RMS error after every step (display units)."""
    cols = [("nominal", {(r, e.channel): e.rms for r, errs in zip(d.runs, d.before, strict=True)
                         for e in errs})]
    for st in d.steps:
        cols.append((st.baseline.name, {(r, e["channel"]): e["rms"] for r, errs in
                                        zip(d.runs, st.baseline.errors, strict=True)
                                        for e in errs}))
    cols.append(("final", {(r, e.channel): e.rms for r, errs in zip(d.runs, d.after, strict=True)
                           for e in errs}))
    rows = []
    for r, errs in zip(d.runs, d.before, strict=True):
        for e in errs:
            f, u = display_unit(e.channel)
            row: dict[str, Any] = {"run": r, "channel": e.channel, "unit": u}
            for label, vals in cols:
                row[label] = vals.get((r, e.channel), math.nan) * f
            rows.append(row)
    return rows


def _evidence_table(rows: Sequence[Mapping[str, Any]], per_parameter: int = 4
                    ) -> list[dict[str, Any]]:
    """The ``per_parameter`` largest-share groups of each parameter, for the report."""
    out: list[dict[str, Any]] = []
    seen: dict[str, int] = {}
    for r in rows:
        n = seen.get(r["parameter"], 0)
        if n < per_parameter:
            out.append({"parameter": r["parameter"], "run": r["run"],
                        "channel": r["channel"], "window": evidence_window_span(r["window"]),
                        "share_%": 100 * r["share"], "pull_%": 100 * r["pull_rel"]})
        seen[r["parameter"]] = n + 1
    return out


def _accepted_evidence(d: Diagnosis) -> list[str]:
    """The evidence table of each accepted effect's own parameters (report lines)."""
    out = []
    for st in d.steps:
        for c in st.ranking:
            rows = [r for r in c.evidence if r["parameter"].startswith("effects.")]
            if c.accepted and rows:
                out.append(f"\n**{c.name}** (accepted in step {st.index + 1}), its own "
                           f"parameters:\n\n{_md_table(_evidence_table(rows))}")
    return out


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        return f"{v:.4g}"
    return str(v)


def _md_table(rows: Sequence[Mapping[str, Any]]) -> str:
    if not rows:
        return "(none)\n"
    cols = list(rows[0])
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    out += ["| " + " | ".join(_fmt(r.get(c, "")) for c in cols) + " |" for r in rows]
    return "\n".join(out) + "\n"


def _plots(d: Diagnosis, out: Path) -> list[Path]:
    import matplotlib  # heavy: only when plotting

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pngs = []
    for k, run in enumerate(d.measured):
        chans = list(d.channels)
        fig, axes = plt.subplots(len(chans), 2, figsize=(12, 2.2 * len(chans)), squeeze=False,
                                 sharex="col")
        t = run.time_s
        for i, c in enumerate(chans):
            f, u = display_unit(c)
            ax = axes[i, 0]
            ax.plot(t, run[c] * f, color="k", lw=0.8, label="measured")
            ax.plot(t, d.results_before[k][c] * f, color="tab:red", lw=0.8, label="model before")
            ax.plot(t, d.results_after[k][c] * f, color="tab:blue", lw=0.8, label="model after")
            ax.set_ylabel(f"{c}\n[{u}]" if u else c, fontsize=8)
            ax = axes[i, 1]
            ax.plot(t, (run[c] - d.results_before[k][c]) * f, color="tab:red", lw=0.7,
                    label="residual before")
            ax.plot(t, (run[c] - d.results_after[k][c]) * f, color="tab:blue", lw=0.7,
                    label="residual after")
            ax.axhline(0, color="grey", lw=0.5)
        axes[0, 0].legend(fontsize=7, loc="best")
        axes[0, 1].legend(fontsize=7, loc="best")
        axes[-1, 0].set_xlabel("time [s]")
        axes[-1, 1].set_xlabel("time [s]")
        fig.suptitle(f"{run.name}: measured and model, before and after")
        fig.tight_layout()
        p = out / f"{run.name}-channels.png"
        fig.savefig(p, dpi=90)
        plt.close(fig)
        pngs.append(p)
    # ranking bar chart
    fig, ax = plt.subplots(figsize=(7, 0.4 * max(len(d.ranking), 2) + 1))
    names = [c.name for c in d.ranking][::-1]
    gains = [100 * c.gain_cv if math.isfinite(c.gain_cv) else 0.0 for c in d.ranking][::-1]
    colors = ["tab:green" if c.accepted else "tab:gray" for c in d.ranking][::-1]
    ax.barh(names, gains, color=colors)
    ax.axvline(100 * RULE["min_gain_cv"], color="k", ls="--", lw=0.8, label="acceptance")
    ax.set_xlabel("held-out error gain vs declared-only calibration [%]")
    ax.legend(fontsize=7)
    fig.tight_layout()
    p = out / "ranking.png"
    fig.savefig(p, dpi=90)
    plt.close(fig)
    pngs.append(p)
    return pngs


def write_report(d: Diagnosis, out_dir: str | os.PathLike[str], *,
                 record: bool = True) -> dict[str, Path]:
    """Write the report (Markdown + PNGs), the calibrated parameter file and the recording.

    Returns
    -------
    dict
        ``report``, ``params``, ``recording`` (when written) and the plots.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    hdr = (f"hmt-mj diagnose of {', '.join(d.runs)}\naccepted effects, in order: "
           f"{', '.join(d.accepted) or 'none'}\n"
           "declared parameters calibrated; the accepted effects (if any) switched on")
    paths["params"] = write_params_toml(d.params_after, out / "calibrated.toml", header=hdr)
    pngs = _plots(d, out)
    for p in pngs:
        paths[p.stem] = p
    if record:
        for k, run in enumerate(d.measured):
            rp = out / (f"{run.name}-overlay.rrd")
            got = record_run(d.results_after[k], rp, label="model_after",
                             overlays=[("measured", run), ("model_before", d.results_before[k])])
            if got is not None:
                paths[f"recording_{run.name}"] = got
    md = [f"# Diagnosis of {', '.join(d.runs)}\n"]
    if d.findings:
        md += ["## Findings on the declared physics (before the ranking)\n",
               *[f"* {f}" for f in d.findings], ""]
    md += [f"**Verdict.** {d.summary}\n",
          f"Accepted effects, in order: **{', '.join(d.accepted) or 'none'}**. Rule: held-out "
          f"gain ≥ {100 * RULE['min_gain_cv']:.0f} %, ΔBIC ≤ {RULE['max_delta_bic']:.0f}, "
          f"own-channel gain ≥ {100 * RULE['min_output_gain']:.0f} %, selected in ≥ "
          f"{100 * RULE['min_inclusion']:.0f} % of the time-block resamples, condition number "
          f"≤ {RULE['max_cond']:.0e}, no effect parameter at a bound or unidentified "
          f"(docs/diagnosis.md). Wall time {d.wall_s:.0f} s with {d.workers} worker(s); "
          f"replays per stage: {', '.join(f'{k} {v}' for k, v in d.replays.items())}.\n",
          "## Error of every channel after each step\n",
          "RMS in display units: the nominal model, the declared-only calibration, then after "
          "each accepted effect (each step refits every parameter of the step's model), and "
          "the final model (after the masking check).\n",
          _md_table(_step_table(d)),
          "\n## Where the fitted parameters get their evidence\n",
          "The baseline's declared parameters, then each accepted effect's own. Per parameter, "
          "the run, channel and shift-locked window that carry its information "
          "(share of ‖J_i‖², largest first, those above 2 %), and the step each would take "
          "alone (pull, relative to the fitted value). Large pulls of opposite sign on large "
          "shares: the parameter is a compromise between samples that disagree, and stands in "
          "for something the model lacks there (docs/diagnosis.md).\n",
          _md_table(_evidence_table(d.baseline.evidence)) if d.baseline.evidence
          else "Not available (no fitted declared parameter).\n",
          *_accepted_evidence(d),
          "\n## Masking check\n",
          ("Not needed (fewer than two effects accepted).\n" if len(d.accepted) + len(d.masked)
           < 2 else _md_table([{"effect": m["name"], "without it": ", ".join(m["without"])
                                or "(declared only)", "gain_cv_%": 100 * m["gain_cv"],
                                "delta_bic": m["delta_bic"], "why dropped": "; ".join(
                                    m["reasons"])} for m in d.masked])
           if d.masked else "Every accepted effect still passes the rule against the "
           "others:\n\n" + _md_table([
               {"effect": m["name"], "without it": ", ".join(m.get("without", ()))
                or "(declared only)", "gain_cv_%": 100 * m["gain_cv"],
                "delta_bic": m["delta_bic"], "own_channels_%": 100 * m["output_gain"],
                "reduced model": "fitted on the way" if m.get("reused")
                else f"refitted ({m['n_sims']} replays)"} for m in d.masking])),
          "\n## Error of every channel, before (nominal) and after\n",
          "NRMS = RMS / span (0.5–99.5 % range of the measured channel, floored); "
          "NCCP is 1 for a perfect match.\n",
          _md_table(d.channel_table()),
          "\n## Ranked candidates\n",
          "![ranking](ranking.png)\n",
          *[_md_table([{"step": st.index + 1, "against": st.baseline.name, "rank": i + 1,
                        "effect": c.name, "gain_cv_%": 100 * c.gain_cv,
                        "delta_bic": c.delta_bic, "own_channels_gain_%": 100 * c.output_gain,
                        "cond": c.cond, "inclusion_%": 100 * c.inclusion,
                        "accepted": c.accepted, "why not": "; ".join(c.reasons)}
                       for i, c in enumerate(st.ranking)]) for st in d.steps if st.ranking],
          "\n### Fitted parameters of every candidate (95 % intervals)\n"]
    for c in (d.baseline, *d.ranking, *(st.baseline for st in d.steps[1:]),
              *(c for st in d.steps[1:] for c in st.ranking)):
        if not c.parameters:
            continue
        md.append(f"\n**{c.name}**" + (f" (step {c.step + 1})" if c.step else "")
                  + (" (accepted)" if c.accepted else "") + "\n")
        md.append(_md_table([{"parameter": q["key"], "unit": q["unit"], "start": q["start"],
                              "value": q["value"], "stderr": q["stderr"],
                              "ci95_lo": q["ci95"][0], "ci95_hi": q["ci95"][1]}
                             for q in c.parameters]))
    md.append("\n## Residual whiteness (Ljung–Box, lag 10, 100 Hz) before and after\n")
    md.append(_md_table([{"run": name, "channel": c,
                          "Q_before": d.residual_before[k][c].ljung_box.q[0],
                          "p_before": d.residual_before[k][c].ljung_box.p[0],
                          "Q_after": d.residual_after[k][c].ljung_box.q[0],
                          "p_after": d.residual_after[k][c].ljung_box.p[0]}
                         for k, name in enumerate(d.runs) for c in d.residual_before[k]]))
    md.append("\n## Not in the library: lines left in the residual\n")
    md.append("Order analysis of every channel whose final residual is not white: spectral "
              "lines locked to a shaft's rotation (order = cycles per revolution) or at a fixed "
              "frequency, present in at least 3 of 4 time segments (docs/diagnosis.md).\n")
    md.append(_md_table([{"channel": x["channel"], "line": x["text"],
                          "prominence": x["prominence"], "share_%": 100 * x["share"],
                          "persistence": x["persistence"]} for x in d.lines])
              if d.lines else "None found.\n")
    md.append("\n## Residual signature after calibration\n")
    for k, name in enumerate(d.runs):
        for r in d.residual_after[k].values():
            md.append(f"- {name}: {r.signature()}")
    md.append("\n## Plots\n")
    for p in pngs:
        if p.stem != "ranking":
            md.append(f"![{p.stem}]({p.name})\n")
    md.append("\n## Files\n")
    md.append(f"- calibrated parameters: `{paths['params'].name}` (load with `--params`)")
    for key, p in paths.items():
        if key.startswith("recording_"):
            md.append(f"- Rerun recording (measured, model before, model after): `{p.name}`")
    rp = out / "report.md"
    rp.write_text("\n".join(md) + "\n", encoding="utf-8")
    paths["report"] = rp
    return paths

