"""The `jaxgait` command line: study, optimize, show.

    jaxgait study sweeps/friction_study.toml [--output DIR] [--fresh] [--quiet]
    jaxgait optimize --knee rk --speed 1.0 --coulomb on [--constraints physical]
    jaxgait show results/friction_study
Exit codes: 0 done, 2 bad configuration or arguments, 130 interrupted (resumable).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _on_off(text: str) -> bool:
    t = text.lower()
    if t in ("on", "true", "1", "yes"):
        return True
    if t in ("off", "false", "0", "no"):
        return False
    raise argparse.ArgumentTypeError(f"expected on or off, got {text!r}")


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not v > 0 or v != v or v == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return v


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="jaxgait", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    st = sub.add_parser("study", help="run (or resume) a sweep described by a TOML file")
    st.add_argument("config")
    st.add_argument("--output", help="results folder (default: the config's study.output)")
    st.add_argument("--fresh", action="store_true", help="ignore an existing checkpoint")
    st.add_argument("--quiet", action="store_true", help="no progress bar")
    op = sub.add_parser("optimize", help="optimise one gait and write it with its figures")
    op.add_argument("--knee", choices=("ck", "rk"), default="ck")
    op.add_argument("--r1", type=float, default=0.05)
    op.add_argument("--r2", type=float, default=0.05)
    op.add_argument("--speed", type=_positive, default=1.0, help="m/s")
    op.add_argument("--coulomb", type=_on_off, default=True, help="on or off")
    op.add_argument("--constraints", choices=("paper", "physical"), default="physical")
    op.add_argument("--starts", type=int, default=4)
    op.add_argument("--seed", type=int, default=0)
    op.add_argument("--output", default=None, help="folder (default results/optimize_...)")
    sh = sub.add_parser("show", help="print the summary of a results folder")
    sh.add_argument("results")
    return ap


def _study(args) -> int:
    from .study.config import ConfigError, load_config
    from .study.run import enable_compilation_cache, run_study

    try:
        cfg = load_config(args.config)
    except ConfigError as e:
        print(f"jaxgait: bad configuration: {e}", file=sys.stderr)
        return 2
    enable_compilation_cache()
    try:
        res = run_study(cfg, output=args.output, fresh=args.fresh, progress=not args.quiet)
    except KeyboardInterrupt:
        print("\njaxgait: interrupted; run the same command again to resume", file=sys.stderr)
        return 130
    out = Path(args.output or cfg.output)
    n_bad = sum(not r["feasible"] for r in res["records"])
    print(f"wrote {out}/report.md: {len(res['records'])} gaits, {n_bad} infeasible, "
          f"{res['run_info']['wall_time_s']:.0f} s")  # fmt: skip
    return 0


def _optimize(args) -> int:
    from .study.config import ConfigError, parse_config
    from .study.run import enable_compilation_cache, run_study

    if args.starts < 1:
        print(f"jaxgait: --starts must be >= 1, got {args.starts}", file=sys.stderr)
        return 2
    knee_tag = args.knee if args.knee == "ck" else f"rk{args.r1:g}-{args.r2:g}"
    tag = f"{knee_tag}_{args.speed:g}_{'on' if args.coulomb else 'off'}_{args.constraints}"
    out = args.output or f"results/optimize_{tag}"
    try:
        cfg = parse_config({
            "study": {"name": f"optimize_{tag}", "output": out, "seed": args.seed,
                      "knees": [args.knee], "r1": args.r1, "r2": args.r2,
                      "coulomb": [args.coulomb], "constraints": [args.constraints],
                      "speeds": [args.speed], "starts": args.starts},
            "search": {"continuation": False},
        })  # fmt: skip
    except ConfigError as e:
        print(f"jaxgait: bad argument: {e}", file=sys.stderr)
        return 2
    enable_compilation_cache()
    res = run_study(cfg, output=out, fresh=True, progress=True)
    r = res["records"][0]
    print(f"{args.knee.upper()} at {args.speed:g} m/s, Coulomb {'on' if args.coulomb else 'off'}, "
          f"{args.constraints} constraints: criterion {r['criterion']:.2f} J/m, "
          f"cost of transport {r['cost_of_transport']:.3f}, "
          f"{'feasible' if r['feasible'] else 'INFEASIBLE'} -> {out}")  # fmt: skip
    return 0


def _show(args) -> int:
    from .study.report import load_results, summarize

    try:
        records, run_info = load_results(args.results)
    except (FileNotFoundError, ValueError) as e:
        print(f"jaxgait: {e}", file=sys.stderr)
        return 2
    print(json.dumps(summarize(records), indent=2, default=str))
    print(f"{len(records)} gaits; run of {run_info.get('finished', '?')}, "
          f"{run_info.get('wall_time_s', float('nan')):.0f} s")  # fmt: skip
    return 0


def _terminate(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    import signal

    # SIGTERM like Ctrl-C: stop at once; checkpoints are atomic, so the run resumes.
    signal.signal(signal.SIGTERM, _terminate)
    return {"study": _study, "optimize": _optimize, "show": _show}[args.cmd](args)


if __name__ == "__main__":
    sys.exit(main())
