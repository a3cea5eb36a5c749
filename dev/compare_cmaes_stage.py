"""The study's CMA-ES stage (`search.cmaes_evals` > 0) against the study without it, on
designs whose stored starts are not their optima: which finds lower optima, and at what
cost in wall time? (docs/study.md, "A population method")

    .venv/bin/python dev/compare_cmaes_stage.py [--cmaes-evals 48000] [--out results/cmaes_stage]

Problems: rolling knees of radii (r1, r2) = (0.1, 0.1), (0.02, 0.1) and (0.1, 0.02), Coulomb
friction on, the "physical" set, 0.5, 1.0 and 1.4 m/s (9 problems). The stored table
holds the (0.05, 0.05) knee's optima only, so every start is another design's gait. Both
runs use sweeps/friction_study.toml's search and exact-stage settings; only cmaes_evals
differs (48,000 by default: the multistart's own budget, 24 starts x 2,000). Each run is
a resumable study in <out>/off and <out>/on (run again, it reads them back); the table
compares, per problem, the search objective after the whole search (multistart,
restarts, cross-seeding; after the CMA-ES stage alone for "cma") and the final criterion
after the exact stage. The first run pays the compiles; the wall times are not a fair
race between the two.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

RADII = [[0.1, 0.1], [0.02, 0.1], [0.1, 0.02]]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cmaes-evals", type=int, default=48000, help="CMA-ES budget per problem")
    ap.add_argument("--out", default="results/cmaes_stage", help="results folder")
    ap.add_argument("--config", default="sweeps/friction_study.toml", help="base study")
    args = ap.parse_args(argv)

    import jaxgait as jg
    from jaxgait.study.config import load_config
    from jaxgait.study.run import run_study

    jg.enable_compilation_cache()
    runs = {}
    for tag, evals in (("off", 0), ("on", args.cmaes_evals)):
        cfg = load_config(args.config, {"search": {"cmaes_evals": evals}})
        # (the base config names knees; radii replaces them)
        cfg = dataclasses.replace(cfg, name=f"cmaes_{tag}", radii=tuple(map(tuple, RADII)),
                                  coulomb=(True,), constraints=("physical",),
                                  speeds=(0.5, 1.0, 1.4))  # fmt: skip
        t0 = time.perf_counter()
        res = run_study(cfg, output=Path(args.out) / tag, progress=False, report=False)
        runs[tag] = {"wall_s": time.perf_counter() - t0, "records": res["records"]}
        print(f"cmaes_evals = {evals}: {time.perf_counter() - t0:.0f} s, "
              f"{res['run_info']['n_converged']} of {len(res['records'])} converged")  # fmt: skip
    rows = []
    print("radii         v    search objective (off / on / cma)    criterion (off / on)")
    for a, b in zip(runs["off"]["records"], runs["on"]["records"], strict=True):
        sa, sb = a["stage_best"]["cross"], b["stage_best"]["cross"]
        sc = b["stage_best"].get("cmaes", float("nan"))
        ca, cb = float(a["criterion"]), float(b["criterion"])
        rows.append({"r1": a["r1"], "r2": a["r2"], "speed": a["speed"], "search_off": sa,
                     "search_on": sb, "cmaes": sc, "criterion_off": ca, "criterion_on": cb,
                     "converged_off": a["converged"], "converged_on": b["converged"],
                     "stage_best_off": a["stage_best"],
                     "stage_best_on": b["stage_best"]})  # fmt: skip
        print(f"({a['r1']:.2f}, {a['r2']:.2f}) {a['speed']:4.1f} {sa:10.2f} / {sb:<10.2f} / "
              f"{sc:<10.2f} {ca:10.4f} / {cb:<10.4f}")  # fmt: skip
    lower = sum(r["search_on"] < r["search_off"] * (1 - 1e-3) for r in rows)
    gap = max(abs(r["criterion_on"] / r["criterion_off"] - 1) for r in rows)
    print(
        f"search objective lower with CMA-ES on {lower} of {len(rows)} problems; "
        f"final criteria differ by at most {gap:.1e} (relative)"
    )
    out = {"cmaes_evals": args.cmaes_evals, "rows": rows,
           "wall_s": {k: v["wall_s"] for k, v in runs.items()}}  # fmt: skip
    Path(args.out).mkdir(parents=True, exist_ok=True)
    (Path(args.out) / "comparison.json").write_text(json.dumps(out, indent=1))
    print(f"wall time: off {runs['off']['wall_s']:.0f} s, on {runs['on']['wall_s']:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
