"""The main job: ``prognosis run``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from bg_core.exceptions import DataError
from prognosis.cli._common import atomic_write_text, default_model, load_model_arg, say

__all__ = ["register"]


def register(sub: Any) -> None:
    """Register ``run``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommand collection.
    """
    p = sub.add_parser("run", help="do the whole job on a model (the embedded default "
                                   "when none is given) and write a report folder")
    p.add_argument("model", nargs="?", default=None,
                   help="model file (default: the shipped EMU traction drive)")
    p.add_argument("--out", default="prognosis-report", help="report folder "
                   "(default ./prognosis-report)")
    p.add_argument("--t-end", type=float, default=None, help="simulated time, s")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from bg_core.causality import assign_causality
    from bg_core.draw import draw_bond_graph, plot_signals
    from bg_core.equations import derive_state_equations, to_latex
    from bg_core.io import equations_to_json

    model = args.model or default_model()
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise DataError(f"--out {out}: cannot create the report folder ({err.strerror})") from None
    bg = load_model_arg(model)
    ca = assign_causality(bg)
    eqs = derive_state_equations(bg, ca)
    say(f"model {bg.name!r}: {len(bg.elements)} elements, {len(bg.bonds)} bonds, "
        f"{eqs.n_states} states, {len(bg.sensors)} sensors/outputs")
    atomic_write_text(out / "equations.json", equations_to_json(eqs) + "\n")
    atomic_write_text(out / "equations.tex", to_latex(eqs) + "\n")
    draw_bond_graph(bg, ca, out / "bond_graph.png")
    draw_bond_graph(bg, ca, out / "bond_graph.svg")
    from bg_core.simulate import simulate

    t_end = args.t_end if args.t_end is not None else 1.0
    res = simulate(eqs, t_end)
    df = res.to_frame()
    tmp = out / ".simulation.csv.tmp"
    df.to_csv(tmp, index=False)
    tmp.replace(out / "simulation.csv")
    plot_signals(res, out / "simulation.png")
    summary = {"model": bg.name, "states": [x.name for x in eqs.states],
               "derivative_causality": list(ca.derivative),
               "simulation": {"status": res.status, "message": res.message, "t_end": t_end}}
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    say(f"simulation: {res.message}")
    say(f"report written to {out.resolve()}: bond_graph.png/.svg, equations.json/.tex, "
        "simulation.csv/.png, summary.json")
    return 0 if res.success else 1
