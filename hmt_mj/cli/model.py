"""Commands about the model itself: ``params``, ``kinematics``, ``export-mjcf``."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from hmt_mj.analysis.plots import plot_speed_ratio_lines
from hmt_mj.cli.options import DEFAULT_OUT, add_json_arg, add_params_arg
from hmt_mj.cli.output import dump_json, print_table
from hmt_mj.experiments.steady import steady_state_points
from hmt_mj.params import load_params
from hmt_mj.physics import kinematics
from hmt_mj.plant.model import build_spec


def cmd_params(args: argparse.Namespace) -> int:
    """Print the resolved parameter set."""
    p = load_params(args.params)
    d = p.to_dict()
    if args.json:
        dump_json(d)
        return 0
    rows = []
    effects = d.pop("effects", {})
    for sec, fields in d.items():
        for name, f in fields.items():
            rows.append({"parameter": f"{sec}.{name}", "value": f["value"], "unit": f["unit"],
                         "source": f["source"]})
    print_table(rows, f"Resolved parameter set ({args.params or 'defaults'}), SI units")
    if effects:
        print_table([{"effect": k, **v} for k, v in effects.items()], "effects switched on")
    else:
        print("effects: none (the nominal model)")
    return 0


def cmd_kinematics(args: argparse.Namespace) -> int:
    """Draw the speed-ratio lines and print the synchronous points."""
    p = load_params(args.params)
    pts = kinematics.sync_points(p)
    model_points = None
    if args.overlay:
        model_points = steady_state_points(p)
    out = plot_speed_ratio_lines(p, args.out, model_points=model_points)
    info = {
        "zero_stroke_odd": kinematics.zero_stroke_odd(p),
        "zero_stroke_even": kinematics.zero_stroke_even(p),
        "sync_points": [{"ranges": f"{s.lower}-{s.upper}", "istroke": s.istroke,
                         "speed_ratio": s.speed_ratio} for s in pts],
        "figure": str(out),
    }
    if model_points is not None:
        info["model_points"] = model_points
    if args.json:
        dump_json(info)
        return 0
    print(f"zero output speed: odd ranges at istroke {info['zero_stroke_odd']:.4f}, even ranges "
          f"at {info['zero_stroke_even']:.4f}")
    print_table(info["sync_points"], "synchronous points")
    if model_points is not None:
        print_table(model_points, "MuJoCo steady-state points")
    print(f"figure: {out}")
    return 0


def cmd_export_mjcf(args: argparse.Namespace) -> int:
    """Write the resolved MJCF."""
    spec = build_spec(load_params(args.params))
    spec.compile()
    xml = spec.to_xml()
    Path(args.out).write_text(xml, encoding="utf-8")
    print(args.out)
    return 0


def add_parsers(sub: Any) -> None:
    """Add ``params``, ``kinematics`` and ``export-mjcf`` to ``hmt-mj``'s subparsers."""
    sp = sub.add_parser("params", help="print the resolved parameter set with units and sources")
    add_params_arg(sp)
    add_json_arg(sp)
    sp.set_defaults(func=cmd_params)
    sp = sub.add_parser("kinematics", help="draw the speed-ratio lines (the paper's Fig 3)")
    add_params_arg(sp)
    add_json_arg(sp)
    sp.add_argument("--out", default=str(DEFAULT_OUT / "kinematics.png"), metavar="PNG")
    sp.add_argument("--overlay", action="store_true",
                    help="overlay the MuJoCo model's steady-state points")
    sp.set_defaults(func=cmd_kinematics)
    sp = sub.add_parser("export-mjcf", help="write the resolved MJCF of the rig")
    add_params_arg(sp)
    sp.add_argument("--out", default="hmt-resolved.xml")
    sp.set_defaults(func=cmd_export_mjcf)
