"""The study's CMA-ES stage (`search.cmaes_evals` > 0) against the study without it, on
designs whose stored starts are not their optima: which finds lower optima, and at what
cost in wall time? (docs/study.md, "A population method")

    .venv/bin/python dev/compare_cmaes_stage.py [--cmaes-evals 4000] [--out results/cmaes_stage]

Problems: rolling knees of radii (r1, r2) = (0.1, 0.1), (0.02, 0.1) and (0.1, 0.02), Coulomb
friction on, the "physical" set, 0.5, 1.0 and 1.4 m/s (9 problems). The stored table
holds the (0.05, 0.05) knee's optima only, so every start is another design's gait. Both
runs use sweeps/friction_study.toml's search and exact-stage settings; only cmaes_evals
differs. Each run is a resumable study in <out>/off and <out>/on; the table compares,
per problem, the search's best value, the final criterion and where the final gait's
lineage started.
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
    ap.add_argument("--cmaes-evals", type=int, default=4000, help="CMA-ES budget per problem")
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
    print("radii         v    search best (off / on)    criterion (off / on)   on/off - 1")
    for a, b in zip(runs["off"]["records"], runs["on"]["records"], strict=True):
        sa, sb = a["exact"]["search_criterion"], b["exact"]["search_criterion"]
        ca, cb = float(a["criterion"]), float(b["criterion"])
        rows.append({"r1": a["r1"], "r2": a["r2"], "speed": a["speed"], "search_off": sa,
                     "search_on": sb, "criterion_off": ca, "criterion_on": cb,
                     "converged_off": a["converged"], "converged_on": b["converged"],
                     "stage_best_on": b.get("stage_best")})  # fmt: skip
        print(f"({a['r1']:.2f}, {a['r2']:.2f}) {a['speed']:4.1f} {sa:10.2f} / {sb:<10.2f} "
              f"{ca:10.3f} / {cb:<10.3f} {cb / ca - 1:+.2%}")  # fmt: skip
    out = {"cmaes_evals": args.cmaes_evals, "rows": rows,
           "wall_s": {k: v["wall_s"] for k, v in runs.items()}}  # fmt: skip
    Path(args.out).mkdir(parents=True, exist_ok=True)
    (Path(args.out) / "comparison.json").write_text(json.dumps(out, indent=1))
    print(f"wall time: off {runs['off']['wall_s']:.0f} s, on {runs['on']['wall_s']:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
