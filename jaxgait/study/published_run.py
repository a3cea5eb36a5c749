"""`make published`: why the published numbers are higher, taken apart.

Three parts, each saved as it finishes (run the command again to resume):

1. the study's procedure replayed (`published.replay` from `published.human_like_start`):
   the 8 series at 1 m/s (knee x Coulomb x set) and CK/RK x Coulomb off/on over the 13
   speeds with the "paper" set, and at 1 m/s each series again from `published.PERTURBED`
   perturbed starts (the spread of where the procedure stops) -> replays.json;
2. the optimum against a prescribed step length, C*(L), solved and certified by the
   study's pipeline (sweeps/published_1ms.toml, sweeps/published_speeds.toml) ->
   step_length_1ms/, step_length_speeds/;
3. the model's interpretive choices, each against its alternative -> choices.json;

then report.md and the figures (`published_report`). Each part runs in a process of its
own (`--part` runs one).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import jaxgait as jg
from jaxgait.files import atomic_write

from . import published as pb
from ._workers import Workers, usable_cores
from .published import MASS, SERIES, SPEEDS, G, quadrature_criterion, replay_key, trapezoid

SWEEPS = {"step_length_1ms": "sweeps/published_1ms.toml",
          "step_length_speeds": "sweeps/published_speeds.toml"}  # fmt: skip
QUOTED_MASS = 45.36  # kg, the study's section IV (the bodies of its Table II sum to 45.052)


def replay_jobs() -> list[tuple[str, float, list]]:
    """One job per (knee, speed): its start is built once and every series replayed
    from it (the start does not depend on the friction or on the set)."""
    jobs = {}
    for k, c, s in SERIES:
        jobs.setdefault((k, 1.0), []).append((c, s))
    for k in ("ck", "rk"):
        for v in SPEEDS:
            for c in (False, True):
                if (c, "paper") not in jobs.setdefault((k, v), []):
                    jobs[(k, v)].append((c, "paper"))
    return [(k, v, series) for (k, v), series in jobs.items()]


def job_keys(knee: str, speed: float, series: list) -> set[str]:
    """The entries of replays.json that the job (knee, speed, series) writes."""
    keys = {f"start/{knee}/{speed:g}"}
    for c, s in series:
        key = replay_key(knee, c, s, speed)
        keys |= {key} | ({f"{key}/start{k}" for k in range(1, pb.PERTURBED + 1)}
                         if speed == 1.0 else set())  # fmt: skip
    if speed == 1.0:
        keys |= {replay_key(knee, c, "paper", speed) + "/margin0.05" for c in (False, True)}
    return keys


def replay_job(knee: str, speed: float, series: list) -> dict:
    """The start at (knee, speed) and the replays of `series` from it (in a worker)."""
    robot = jg.hydroid(knee)
    start = pb.human_like_start(robot, speed)
    out = {"start": {"p": [float(x) for x in start.p], "step_length": start.step_length,
                     "feasible": start.feasible, "max_violation": start.max_violation}}  # fmt: skip
    for c, s in series:
        rep = pb.replay(robot, jg.hydroid_actuators(c), speed, start.p, s)
        out[replay_key(knee, c, s, speed)] = rep.as_dict()
        for k in range(1, pb.PERTURBED + 1) if speed == 1.0 else ():  # the spread
            rep = pb.replay(robot, jg.hydroid_actuators(c), speed,
                            pb.perturbed_start(start.p, k), s)  # fmt: skip
            out[replay_key(knee, c, s, speed) + f"/start{k}"] = rep.as_dict()
    if speed == 1.0:  # the margin's effect (choices.json): jaxgait's search margin
        for c in (False, True):
            rep = pb.replay(robot, jg.hydroid_actuators(c), speed, start.p, "paper", margin=0.05)
            out[replay_key(knee, c, "paper", speed) + "/margin0.05"] = rep.as_dict()
    return out


def run_replays(out: Path, say) -> dict:
    """Every replay job not yet in out/replays.json, on one worker per core."""
    path = out / "replays.json"
    done = json.loads(path.read_text()) if path.exists() else {}
    todo = [j for j in replay_jobs() if not job_keys(*j) <= done.keys()]
    say(f"replays: {len(todo)} of {len(replay_jobs())} (knee, speed) jobs to run")
    t0 = time.perf_counter()
    n = 2 if len(todo) >= 2 and len(usable_cores()) >= 2 else 0
    with Workers(n) as pool:
        results = (pool.map_unordered(replay_job, todo) if pool.n >= 2
                   else enumerate(replay_job(*j) for j in todo))  # fmt: skip
        for n, (i, res) in enumerate(results):
            knee, v, _ = todo[i]
            done[f"start/{knee}/{v:g}"] = res.pop("start")
            done.update(res)
            atomic_write(path, json.dumps(done, indent=1).encode())
            say(f"replays: {n + 1}/{len(todo)} done ({knee} {v:g} m/s, "
                f"{time.perf_counter() - t0:.0f} s)")  # fmt: skip
    return done


def run_sweeps(out: Path, say) -> dict[str, list]:
    """C*(L): the two step-length studies (resumed from their checkpoints)."""
    from .config import load_config
    from .records import to_plain
    from .run import run_study

    records = {}
    for name, config in SWEEPS.items():
        say(f"step-length study {config}")
        res = run_study(load_config(config), output=out / name, progress=True, report=False)
        records[name] = [r.to_dict() for r in res["records"]]  # as gaits.json keeps them
        atomic_write(out / name / "records.json",
                     json.dumps(to_plain(records[name]), indent=1).encode())  # fmt: skip
    return records


def run_choices(out: Path, records: list, replays: dict, say) -> list[dict]:
    """Each interpretive choice of the model at 1 m/s, the "paper" set: its C* (or CoT)
    under the model's reading and under the alternative (out/choices.json)."""
    path = out / "choices.json"
    if path.exists():
        return json.loads(path.read_text())
    rows = []
    free = {
        (r["knee"], bool(r["coulomb"])): r
        for r in records
        if r["constraints"] == "paper" and r["speed"] == 1.0 and not r.get("prescribed_step")
    }
    for (knee, c), r in sorted(free.items()):
        C, name = float(r["criterion"]), f"{knee.upper()} Coulomb {'on' if c else 'off'}"
        rows.append(_row("mass in the cost of transport", name, f"{MASS} kg (sum of Table II)",
                         C / (MASS * G), f"{QUOTED_MASS} kg (quoted)", C / (QUOTED_MASS * G),
                         "CoT"))  # fmt: skip
        rows.append(_row("distance d in (2/d) integral", name, "d = stride (2 steps)", C,
                         "d = one step", 2.0 * C, "C* [J/m]"))  # fmt: skip
        robot, act = jg.hydroid(knee), jg.hydroid_actuators(c)
        for n in (17, 65):
            say(f"choices: {name}, {n} samples")
            res = jg.solve_exact(robot, act, np.asarray(r["p"]), 1.0, "paper", n)
            c_n = res.criterion if res.certified else float("nan")
            rows.append(_row("samples per step (Gauss-Lobatto)", name, "33", C, str(n), c_n,
                             "C* [J/m]"))  # fmt: skip
        s_t, w_t = trapezoid(33)
        rows.append(_row("quadrature of the 33 samples", name, "Gauss-Lobatto nodes", C,
                         "equally spaced, trapezoid rule (same gait: first order, envelope)",
                         quadrature_criterion(robot, act, r["p"], 1.0, s_t, w_t),
                         "C* [J/m]"))  # fmt: skip
        ev = jg.evaluate(robot, act, np.asarray(r["p"]), 1.0, 33, "paper", criterion="C_motor")
        rows.append(_row("Joule losses on", name, "the joint torque", C,
                         "the motor torque (same gait: an upper bound)", float(ev.criterion),
                         "C* [J/m]"))  # fmt: skip
        key = replay_key(knee, c, "paper", 1.0)
        if key in replays and key + "/margin0.05" in replays:
            c0, c5 = replays[key]["criterion"], replays[key + "/margin0.05"]["criterion"]
            rows.append(_row("the replay's penalty margin", name, "0 (the study's)", c0,
                             "0.05 (jaxgait's search)", c5, "replay C [J/m]"))  # fmt: skip
    atomic_write(path, json.dumps(rows, indent=1).encode())
    return rows


def _row(choice, series, ours, ours_value, other, other_value, unit) -> dict:
    return {"choice": choice, "series": series, "model": ours,
            "model_value": float(ours_value), "alternative": other,
            "alternative_value": float(other_value), "unit": unit}  # fmt: skip


PARTS = ("replays", "sweeps", "report")


def run_part(part: str, out: Path, say) -> None:
    """One part, resumed from what `out` holds: the replays, the two step-length studies,
    or the interpretive choices with report.md and the figures."""
    jg.enable_compilation_cache()
    if part == "replays":
        run_replays(out, say)
    elif part == "sweeps":
        run_sweeps(out, say)
    else:
        from .published_report import write_report

        replays = json.loads((out / "replays.json").read_text())
        sweeps = {name: json.loads((out / name / "records.json").read_text()) for name in SWEEPS}
        choices = run_choices(out, sweeps["step_length_1ms"], replays, say)
        write_report(out, replays, sweeps, choices)
        say(f"wrote {out / 'report.md'}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m jaxgait.study.published_run",
                                 description=__doc__.split("\n\n")[0])  # fmt: skip
    ap.add_argument("--output", default="docs/results/published", metavar="DIR")
    ap.add_argument("--part", choices=PARTS, default=None,
                    help="run one part (default: each in turn, each in a new process)")  # fmt: skip
    args = ap.parse_args(argv)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()

    def say(text):
        print(f"[{time.perf_counter() - t0:6.0f} s] {text}", file=sys.stderr, flush=True)

    if args.part:
        run_part(args.part, out, say)
        return 0
    # NOTE: each part in a new process started with -c, not -m. When this module is the
    # process's main module (python -m), the exact stage's worker processes, which
    # import the main module before their start-up pins them to a core, took 2.4x as
    # long and ended at other rounding (KKT residuals 2.7e-8 against 6.9e-10 on the same
    # search results); the same call started with -c gives the study's own numbers and
    # speed (docs/benchmarks.md, "make published"). Why the main module's import
    # matters was not found.
    for part in PARTS:
        say(f"part {part}")
        argv = ["--output", str(out), "--part", part]
        call = f"from jaxgait.study.published_run import main; raise SystemExit(main({argv!r}))"
        if subprocess.run([sys.executable, "-c", call]).returncode:
            say(f"part {part} failed; run the command again to resume")
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
