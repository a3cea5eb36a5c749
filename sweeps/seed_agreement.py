"""Run a study with several seeds and count the problems whose optima agree.

    .venv/bin/python sweeps/seed_agreement.py sweeps/friction_study.toml --seeds 0 1 2

Each seed runs into results/<name>_seed<k>/ (resumable, like any study); then, per
problem, the seeds' criteria are compared: a problem agrees when every seed's value
lies within --tol (default 1 %) of the seeds' best. Prints the count and the problems
that disagree, and writes results/<name>_seeds.json.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def agreement(runs: list[list[dict]], tol: float) -> dict:
    """Per-problem agreement of several runs' records (same problems, any order)."""
    key = lambda r: (r["knee"], r["r1"], r["r2"], bool(r["coulomb"]), r["constraints"],
                     round(float(r["speed"]), 9))  # fmt: skip
    tables = [{key(r): r for r in recs} for recs in runs]
    rows = []
    for k in sorted(tables[0]):
        vals = [float(t[k]["criterion"]) if t[k]["feasible"] else float("inf") for t in tables]
        best = min(vals)
        ok = all(v <= best * (1 + tol) for v in vals)
        rows.append({"problem": list(k), "criteria": vals, "agree": bool(ok)})
    n_ok = sum(r["agree"] for r in rows)
    return {"n_problems": len(rows), "n_agree": n_ok, "tol": tol, "rows": rows}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("config", help="study TOML file")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="seeds to run")
    ap.add_argument("--tol", type=float, default=0.01, help="relative agreement tolerance")
    ap.add_argument("--quiet", action="store_true", help="no progress lines")
    ap.add_argument(
        "--with",
        dest="existing",
        metavar="DIR",
        nargs="*",
        default=[],
        help="finished runs of the same config (results folders) to compare too",
    )
    args = ap.parse_args(argv)

    import jaxgait as jg
    from jaxgait.study.config import ConfigError, load_config
    from jaxgait.study.run import run_study

    try:
        base = load_config(args.config)
    except ConfigError as e:
        print(f"seed_agreement: bad configuration: {e}", file=sys.stderr)
        return 2
    jg.enable_compilation_cache()
    from jaxgait.study.io import load_results

    runs, walls = [], []
    for d in args.existing:
        recs, info = load_results(d)
        runs.append([r.to_dict() if hasattr(r, "to_dict") else r for r in recs])
        walls.append(info.get("wall_time_s"))
        print(f"{d}: seed {info.get('seed')}, {info.get('n_converged')} converged (given)")
    for s in args.seeds:
        cfg = load_config(args.config, {"study": {"seed": s}})
        out = Path(base.output).parent / f"{base.name}_seed{s}"
        res = run_study(cfg, output=out, progress=not args.quiet)
        runs.append([r.to_dict() for r in res["records"]])  # GaitRecords as gaits.json keeps them
        walls.append(res["run_info"]["wall_time_s"])
        print(f"seed {s}: {res['run_info']['n_converged']} of {len(res['records'])} converged, "
              f"{walls[-1]:.0f} s -> {out}")  # fmt: skip
    agr = agreement(runs, args.tol)
    agr.update(seeds=args.seeds, existing=args.existing, wall_time_s=walls)
    path = Path(base.output).parent / f"{base.name}_seeds.json"
    path.write_text(json.dumps(agr, indent=1))
    print(f"{agr['n_agree']} of {agr['n_problems']} problems agree within "
          f"{100 * args.tol:g} % over seeds {args.seeds} ({path})")  # fmt: skip
    for r in agr["rows"]:
        if not r["agree"]:
            print("  disagree:", r["problem"], [f"{v:.2f}" for v in r["criteria"]])
    return 0


if __name__ == "__main__":
    sys.exit(main())
