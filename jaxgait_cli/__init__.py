"""The `jaxgait` command line: study, optimize, show.

    jaxgait study sweeps/friction_study.toml [--output DIR] [--fresh] [--quiet]
    jaxgait optimize --knee rk --speed 1.0 --coulomb on [--constraints physical] [--drive SPEC]
    jaxgait show results/friction_study

This package imports no JAX, so that `--help`, argument and configuration errors and
each command's first status line come at once; a command's work (`_commands`) imports
jaxgait when it starts. It is a top-level package because importing anything inside
`jaxgait/` first runs `jaxgait/__init__.py`, which imports JAX (seconds).

Exit codes: 0 done; 2 nothing was done: bad arguments or configuration, an unusable
output folder, a folder in use by another run, an unreadable checkpoint; 3 `optimize`
wrote a gait whose search did not converge or that is infeasible; 130 interrupted by
SIGINT or SIGTERM (`study` resumes from its checkpoint when run again).
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import signal
import sys
import threading
import types
import warnings
from pathlib import Path

from . import _drives
from ._common import EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE, UsageError, say

_EPILOG = """\
exit codes: 0 done; 2 nothing done (bad arguments or configuration, unusable --output,
folder in use by another run, unreadable checkpoint); 3 optimize: the search did not
converge or the gait is infeasible (it is still written); 130 interrupted (SIGINT or
SIGTERM; study resumes when run again)"""

_DEFAULT_RADIUS = 0.05  # m, the HYDROID's rolling-knee radii (jaxgait.hydroid)


# --------------------------------------------------------------------------------------
# argument types and the parser


def _on_off(text: str) -> bool:
    t = text.lower()
    if t in ("on", "true", "1", "yes"):
        return True
    if t in ("off", "false", "0", "no"):
        return False
    raise argparse.ArgumentTypeError(f"expected on or off, got {text!r}")


def _number(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return v


def _positive(text: str) -> float:
    v = _number(text)
    if not v > 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return v


def _count(lo: int):
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if v < lo:
            raise argparse.ArgumentTypeError(f"expected an integer >= {lo}, got {text!r}")
        return v

    return parse


def _cache_dir() -> str:
    return os.environ.get("JAXGAIT_CACHE") or "~/.cache/jaxgait/xla"


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions wrapped to the terminal; the epilog (exit codes) kept as written."""

    def _fill_text(self, text, width, indent):
        if text.startswith("exit codes"):
            return super()._fill_text(text, width, indent)
        return argparse.HelpFormatter._fill_text(self, text, width, indent)


def parser() -> argparse.ArgumentParser:
    """The argument parser of `jaxgait` (every option with its unit and default)."""
    fmt = _Formatter
    ap = argparse.ArgumentParser(
        prog="jaxgait", description="Energy-optimal walking gaits of the HYDROID biped.",
        epilog=_EPILOG, formatter_class=fmt,
    )  # fmt: skip
    sub = ap.add_subparsers(dest="cmd", required=True, metavar="{study,optimize,show}")
    _study_parser(sub)
    _optimize_parser(sub)
    _show_parser(sub)
    return ap


_QUIET = "no status lines or progress on stderr (results and errors still print)"


def _study_parser(sub) -> None:
    fmt = _Formatter
    st = sub.add_parser(
        "study", help="run (or resume) a sweep described by a TOML file", epilog=_EPILOG,
        formatter_class=fmt,
        description="Run a sweep (knees x Coulomb x constraint sets x speeds), checkpointed: "
        "run the same command again after an interruption to resume. Writes gaits.json, "
        "summary.csv, report.md and the figures into the output folder.",
    )  # fmt: skip
    st.add_argument("config", help="study TOML file (sweeps/friction_study.toml lists every key)")
    st.add_argument("--output", metavar="DIR",
                    help="results folder (default: the config's study.output)")  # fmt: skip
    st.add_argument("--fresh", action="store_true",
                    help="start over, deleting the folder's checkpoint (default: resume "
                    "from it when there is one)")  # fmt: skip
    st.add_argument("--quiet", action="store_true", help=_QUIET)


def _optimize_parser(sub) -> None:
    fmt = _Formatter
    op = sub.add_parser(
        "optimize", help="optimise one gait; write gait.json and gait.png", epilog=_EPILOG,
        formatter_class=fmt,
        description="Search the energy-optimal gait of one problem (one knee, friction "
        "setting, constraint set and speed) and print its criterion, cost of transport, "
        "feasibility and convergence. Writes gait.json (the record) and gait.png.",
    )  # fmt: skip
    op.add_argument("--knee", choices=("ck", "rk"), default="ck",
                    help="ck: revolute knees; rk: rolling knees of radii r1, r2 "
                    "(default: ck)")  # fmt: skip
    op.add_argument("--r1", type=_number, default=None, metavar="M",
                    help=f"rolling-knee radius on the tibia, in m, 0 to 0.3; rk only "
                    f"(default: {_DEFAULT_RADIUS})")  # fmt: skip
    op.add_argument("--r2", type=_number, default=None, metavar="M",
                    help=f"rolling-knee radius on the thigh, in m, 0 to 0.3; rk only "
                    f"(default: {_DEFAULT_RADIUS})")  # fmt: skip
    op.add_argument("--speed", type=_positive, default=1.0, metavar="M/S",
                    help="walking speed in m/s, > 0; the stored starting gaits cover "
                    "0.2 to 1.4 m/s (default: 1.0)")  # fmt: skip
    op.add_argument("--coulomb", type=_on_off, default=True, metavar="{on,off}",
                    help="Coulomb friction in the joints (default: on)")  # fmt: skip
    op.add_argument("--constraints", choices=("paper", "physical"), default="physical",
                    help="paper: the published study's constraints; physical: also foot "
                    "clearance, no slip and a landing impact (default: physical)")  # fmt: skip
    op.add_argument("--step-length", type=_positive, default=None, metavar="M",
                    help="prescribe the step length in m (> 0, at most 1.5), met to "
                    "1e-7 m (default: free)")  # fmt: skip
    op.add_argument("--hip-min", type=_positive, default=None, metavar="M",
                    help="keep the hip at least this high above the support sole, in m, "
                    "at every instant (default: no bound)")  # fmt: skip
    op.add_argument("--hip-max", type=_positive, default=None, metavar="M",
                    help="keep the hip at most this high, in m (default: no bound)")  # fmt: skip
    op.add_argument("--clearance", type=_number, default=None, metavar="M",
                    help="the swing foot's clearance at mid-step, in m, 0 to 0.3; physical "
                    "constraints only (default: 0.02)")  # fmt: skip
    op.add_argument("--clearance-power", type=_number, default=None, metavar="P",
                    help="the clearance profile h (4 s (1 - s))^P over the step's time "
                    "s = t/T, P >= 1: smaller is wider; physical constraints only "
                    "(default: 2)")  # fmt: skip
    _friction_options(op)
    _drives.add_option(op)
    op.add_argument("--starts", type=_count(1), default=48, metavar="N",
                    help="starting gaits: the stored ones (this configuration, the others "
                    "at this speed, the neighbouring speeds) and a seeded Latin hypercube "
                    "around them (default: 48)")  # fmt: skip
    op.add_argument("--seed", type=_count(0), default=0, metavar="N",
                    help="seed of the perturbed starts (default: 0)")  # fmt: skip
    op.add_argument("--search", metavar="TOML", default=None,
                    help="take the [search] settings (budgets, tolerances, n_samples) from "
                    "this study file, e.g. sweeps/quick.toml for a quick look (default: "
                    "the built-in settings of jaxgait.study.StudyConfig)")  # fmt: skip
    op.add_argument("--output", metavar="DIR", default=None,
                    help="folder for gait.json and gait.png (default: one named after "
                    "the problem, e.g. results/optimize_ck_1_on_physical)")  # fmt: skip
    op.add_argument("--quiet", action="store_true", help=_QUIET)


def _friction_options(op) -> None:
    """The transmission's friction models (docs/friction.md), every joint alike: a study
    file's [friction] load, load_back, static_excess, stribeck_speed."""
    op.add_argument("--friction-load", type=_number, default=None, metavar="MU",
                    help="the transmission's load-dependent friction while the motor drives "
                    "the joint: a loss of MU |torque x rate| at every joint, MU >= 0; a gear "
                    "of efficiency eta has MU = (1 - eta) / eta (default: 0, none; "
                    "docs/friction.md)")  # fmt: skip
    op.add_argument("--friction-load-back", type=_number, default=None, metavar="MU",
                    help="the same while the joint drives the motor (back-driven): "
                    "1 - eta_back, >= 0 (default: 0, none)")  # fmt: skip
    op.add_argument("--stribeck-excess", type=_number, default=None, metavar="NM",
                    help="the Stribeck friction's excess of static over Coulomb friction "
                    "Cst - Cs at every joint, in N m, >= 0 (default: 0, none)")  # fmt: skip
    op.add_argument("--stribeck-speed", type=_number, default=None, metavar="RADS",
                    help="the rate at which the Stribeck excess fades, exp(-(rate / "
                    "RADS)^2), in rad/s, > 0; with --stribeck-excess only (default: "
                    "0.1)")  # fmt: skip


def _show_parser(sub) -> None:
    fmt = _Formatter
    sh = sub.add_parser(
        "show", help="print the summary of a results folder", epilog=_EPILOG,
        formatter_class=fmt,
        description="Print the readable summary of a results folder: a study's table "
        "(cost of transport near 1 m/s beside the published values, RK savings, Coulomb "
        "ratios) or an optimize run's gait.",
    )  # fmt: skip
    sh.add_argument("results", metavar="DIR",
                    help="a folder written by `jaxgait study` (gaits.json) or `jaxgait "
                    "optimize` (gait.json)")  # fmt: skip
    sh.add_argument("--quiet", action="store_true", help=_QUIET)


# --------------------------------------------------------------------------------------
# checks that need no JAX


def config_module():
    """jaxgait/study/config.py (with the errors.py it imports), loaded without importing
    the jaxgait package.

    NOTE: the two modules import only the standard library; loading them from the study's
    folder as a stand-in package of a private name, whose __init__ is not run, skips
    jaxgait/__init__.py and its JAX import. Their classes are not those of
    `jaxgait.study.config` and `jaxgait.study.errors`, so the commands parse the config
    again once JAX is loaded.
    """
    if "jaxgait.study.config" in sys.modules:
        return sys.modules["jaxgait.study.config"]
    name = "_jaxgait_cli_study"
    if f"{name}.config" not in sys.modules:
        spec = importlib.util.find_spec("jaxgait")  # finds, does not import, the package
        if spec is None or not spec.submodule_search_locations:
            raise ImportError("the jaxgait package is not installed")
        package = types.ModuleType(name)  # the study folder, its __init__ left out
        package.__path__ = [str(Path(list(spec.submodule_search_locations)[0]) / "study")]
        sys.modules[name] = package
        try:
            importlib.import_module(f"{name}.config")
        except ImportError:  # it grew a jaxgait import: the slow way (tests/test_cli.py)
            for key in [k for k in sys.modules if k == name or k.startswith(f"{name}.")]:
                del sys.modules[key]
            return importlib.import_module("jaxgait.study.config")
    return sys.modules[f"{name}.config"]


def check_output(path: str, what: str = "--output") -> None:
    """Raise UsageError unless `path` is a folder that exists and is writable, or one
    that can be created (its nearest existing ancestor is a writable folder)."""
    if not str(path).strip():
        raise UsageError(f"{what} is empty; name a folder")
    p = Path(path)
    if p.exists():
        if not p.is_dir():
            raise UsageError(f"{what} {str(path)!r} is an existing file, not a folder; "
                             "choose another")  # fmt: skip
        if not os.access(p, os.W_OK | os.X_OK):
            raise UsageError(f"{what} {str(path)!r} is a folder this user cannot write")
        return
    if os.path.lexists(p):
        raise UsageError(f"{what} {str(path)!r} is a broken symbolic link")
    parent = p.parent
    while not os.path.lexists(parent) and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise UsageError(f"{what} {str(path)!r} cannot be created: {str(parent)!r} is "
                         "not a folder")  # fmt: skip
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"{what} {str(path)!r} cannot be created: {str(parent)!r} is not "
                         "writable")  # fmt: skip


def _n_problems(cfg) -> int:
    legs = len(cfg.radii) if cfg.radii else len(cfg.knees)
    return legs * len(cfg.coulomb) * len(cfg.constraints) * len(cfg.speeds)


def _compiling(n: int, starts: int) -> str:
    return (f"loading JAX and compiling the search for {n} problem{'s' if n != 1 else ''} "
            f"x {starts} start{'s' if starts != 1 else ''} (first run: about a minute; "
            f"later runs use the cache at {_cache_dir()}) ...")  # fmt: skip


# --------------------------------------------------------------------------------------
# the commands: checks and the first line here, the work in _commands


def _study(args) -> int:
    C = config_module()
    try:
        cfg = C.load_config(args.config)
    except C.ConfigError as e:
        raise UsageError(f"bad configuration: {e}") from None
    out = args.output if args.output is not None else cfg.output
    check_output(out, "--output" if args.output is not None else f"study.output of {args.config}")
    resume = "" if args.fresh or not (Path(out) / "checkpoint.npz").exists() else "resuming; "
    say(args, f"{args.config} -> {out}; {resume}{_compiling(_n_problems(cfg), cfg.starts)}")
    from ._commands import study

    return study(args, out)


def optimize_document(args, config=None) -> dict:
    """The study document (as a TOML file would give it) of one optimize problem
    (`config`: the config module, which reads the --drive options; default
    `config_module()`)."""
    if args.knee == "ck" and (args.r1 is not None or args.r2 is not None):
        given = " and ".join(f"--{n} {getattr(args, n):g}" for n in ("r1", "r2")
                             if getattr(args, n) is not None)  # fmt: skip
        raise UsageError(f"{given}: knee radii apply to rolling knees only; add --knee rk "
                         "or drop them")  # fmt: skip
    study = {"name": "optimize", "seed": args.seed, "knees": [args.knee],
             "coulomb": [args.coulomb], "constraints": [args.constraints],
             "speeds": [args.speed], "starts": args.starts}  # fmt: skip
    if args.step_length is not None:
        study["step_lengths"] = [args.step_length]
    for name in LIMIT_OPTIONS:
        if getattr(args, name) is not None:
            study[name] = getattr(args, name)
    friction = {key: getattr(args, dest) for dest, key in FRICTION_OPTIONS.items()
                if getattr(args, dest) is not None}  # fmt: skip
    if args.knee == "rk":
        study["r1"] = _DEFAULT_RADIUS if args.r1 is None else args.r1
        study["r2"] = _DEFAULT_RADIUS if args.r2 is None else args.r2
    doc = {"study": study}
    if args.search is not None:
        doc["search"] = _search_table(args.search)
    if friction:
        doc["friction"] = friction
    drives = _drives.tables(args, config or config_module())
    if drives:
        doc["drives"] = drives
    return doc


def _search_table(path: str) -> dict:
    import tomllib

    try:
        data = tomllib.loads(Path(path).read_text())
    except OSError as e:
        raise UsageError(f"--search {path!r}: cannot read it ({e.strerror})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise UsageError(f"--search {path!r}: not valid TOML ({e})") from None
    search = data.get("search")
    if not isinstance(search, dict) or not search:
        raise UsageError(f"--search {path!r} has no [search] table")
    return search


LIMIT_OPTIONS = ("hip_min", "hip_max", "clearance", "clearance_power")  # study keys too
# the friction models' options (their dest) and their keys in a study file's [friction]
FRICTION_OPTIONS = {
    "friction_load": "load",
    "friction_load_back": "load_back",
    "stribeck_excess": "static_excess",
    "stribeck_speed": "stribeck_speed",
}
_OPTIONS = {"study.speeds": "--speed", "study.r1": "--r1", "study.r2": "--r2",
            "study.starts": "--starts", "study.seed": "--seed",
            "study.step_lengths": "--step-length",
            **{f"study.{n}": "--" + n.replace("_", "-") for n in LIMIT_OPTIONS},
            **{f"friction.{k}": "--" + n.replace("_", "-")
               for n, k in FRICTION_OPTIONS.items()}}  # fmt: skip


def option_message(message: str, args) -> str:
    """A ConfigError about the optimize document, in terms of the options given."""
    drive = _drives.message(message, args)
    if drive is not None:
        return drive
    key, sep, rest = message.partition(" = ")
    if sep and key in _OPTIONS:
        value = rest.partition(": ")[0].strip("[]")
        return f"{_OPTIONS[key]} {value}: {rest.partition(': ')[2]}"
    if sep and key.startswith("search."):
        return f"--search {args.search}: {message}"
    return f"bad argument: {message}"


def default_output(args) -> str:
    if args.knee == "ck":
        knee = "ck"
    else:
        r1 = _DEFAULT_RADIUS if args.r1 is None else args.r1
        r2 = _DEFAULT_RADIUS if args.r2 is None else args.r2
        knee = f"rk{r1:g}-{r2:g}"
    step = "" if args.step_length is None else f"_L{args.step_length:g}"
    tags = {"hip_min": "hmin", "hip_max": "hmax", "clearance": "h", "clearance_power": "p"}
    tags.update(friction_load="mu", friction_load_back="mub", stribeck_excess="cst",
                stribeck_speed="vs")  # fmt: skip
    step += "".join(f"_{tags[n]}{getattr(args, n):g}" for n in (*LIMIT_OPTIONS, *FRICTION_OPTIONS)
                    if getattr(args, n) is not None)  # fmt: skip
    return (f"results/optimize_{knee}_{args.speed:g}_{'on' if args.coulomb else 'off'}"
            f"_{args.constraints}{step}{_drives.output_tag(args)}")  # fmt: skip


def _limits_text(args) -> str:
    """The gait limits and friction models given, as the progress line names them."""
    words = {
        "hip_min": ("hip >=", " m"),
        "hip_max": ("hip <=", " m"),
        "clearance": ("clearance", " m"),
        "clearance_power": ("clearance power", ""),
        "friction_load": ("transmission mu", ""),
        "friction_load_back": ("mu_back", ""),
        "stribeck_excess": ("Stribeck excess", " N m"),
        "stribeck_speed": ("Stribeck speed", " rad/s"),
    }
    return "".join(f", {words[n][0]} {getattr(args, n):g}{words[n][1]}"
                   for n in (*LIMIT_OPTIONS, *FRICTION_OPTIONS)
                   if getattr(args, n) is not None)  # fmt: skip


def _drive_text(doc) -> str:
    """The linear drives given, as the progress line names them."""
    return "".join(f", a linear drive at the {d['joint'].replace('_', ' ')}"
                   for d in doc.get("drives", []))  # fmt: skip


def _optimize(args) -> int:
    C = config_module()
    doc = optimize_document(args, C)
    try:
        C.parse_config(doc, "the arguments")
    except C.ConfigError as e:
        raise UsageError(option_message(str(e), args)) from None
    out = args.output if args.output is not None else default_output(args)
    check_output(out)
    study_files = [n for n in ("gaits.json", "report.md") if (Path(out) / n).exists()]
    if study_files:  # optimize starts afresh: it would delete the study's checkpoint
        raise UsageError(f"--output {out!r} holds a study's results ({', '.join(study_files)}); "
                         "choose another folder")  # fmt: skip
    r = "" if args.knee == "ck" else f" (r1 {doc['study']['r1']:g} m, r2 {doc['study']['r2']:g} m)"
    say(args, f"{args.knee.upper()}{r} at {args.speed:g} m/s, Coulomb "
        f"{'on' if args.coulomb else 'off'}, {args.constraints} constraints"
        f"{'' if args.step_length is None else f', step length {args.step_length:g} m'}"
        f"{_limits_text(args)}{_drive_text(doc)} -> {out}; "
        f"{_compiling(1, args.starts)}")  # fmt: skip
    from ._commands import optimize

    return optimize(args, doc, out)


def _show(args) -> int:
    folder = Path(args.results)
    if not folder.is_dir():
        what = "is a file, not a folder" if folder.exists() else "does not exist"
        raise UsageError(f"{args.results!r} {what}; name a folder written by jaxgait study "
                         "or optimize")  # fmt: skip
    if (folder / "gait.json").is_file() and not (folder / "gaits.json").is_file():
        from ._format import gait_lines, load_gait

        rec = load_gait(folder / "gait.json")
        print("\n".join(gait_lines(rec, str(folder / "gait.json"))))
        return EXIT_OK
    if not (folder / "gaits.json").is_file() and (folder / "checkpoint.npz").is_file():
        raise UsageError(f"{args.results!r} holds only a checkpoint: a run in progress or "
                         "interrupted (run its study command again to finish it)")  # fmt: skip
    if not (folder / "gaits.json").is_file():
        raise UsageError(f"{args.results!r} holds no results (no gaits.json or gait.json); "
                         "run jaxgait study or optimize into it first")  # fmt: skip
    say(args, f"reading {folder / 'gaits.json'} (loading JAX) ...")
    from ._commands import show

    return show(args)


_COMMANDS = {"study": _study, "optimize": _optimize, "show": _show}


# --------------------------------------------------------------------------------------
# signals: one line and exit code 130, whatever the process is doing


class _Interrupt:
    """SIGINT and SIGTERM end the command with one line and exit code 130.

    The handler prints the line and ends the process with `os._exit(130)`: no unwinding,
    which is as safe as SIGKILL (the study survives that: its files are replaced
    atomically, temporary ones are swept by the next run, and the lock is the kernel's),
    and safer than a KeyboardInterrupt raised at any point of JAX's own code (one raised
    while jaxlib is being imported crashes the interpreter at exit with SIGSEGV).

    NOTE: a signal that arrives while the main thread is inside a long C++ call that
    releases the GIL (an XLA compilation takes a minute) runs no Python handler until
    that call returns. The C-level handler writes the signal number to the wakeup fd at
    once; a watchdog thread reading it ends the process if the main thread has not
    within `grace` seconds.
    """

    def __init__(self, grace: float = 1.0):
        self.grace = grace
        self.cmd = None
        self.hint = ""
        self._said = threading.RLock()  # re-entrant: a second signal while printing
        self._done = False

    def message(self, signum=None) -> None:
        with self._said:
            if self._done:
                return
            self._done = True
        name = signal.Signals(signum).name if signum else "interrupt"
        who = f"jaxgait {self.cmd}" if self.cmd else "jaxgait"
        print(f"\n{who}: interrupted ({name}){self.hint}", file=sys.stderr, flush=True)

    def stop(self, signum) -> None:
        self.message(signum)
        for stream in (sys.stdout, sys.stderr):  # os._exit flushes nothing
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(EXIT_INTERRUPTED)

    def _handle(self, signum, frame):
        self.stop(signum)

    def _watch(self, rfd: int, finished: threading.Event) -> None:
        try:
            while data := os.read(rfd, 16):  # b"" once __exit__ closes the write end
                signums = [b for b in data if b in (signal.SIGINT, signal.SIGTERM)]
                if signums and not finished.wait(self.grace):
                    self.stop(signums[0])
        except OSError:
            pass
        finally:
            os.close(rfd)

    def __enter__(self):
        self._installed = threading.current_thread() is threading.main_thread()
        if not self._installed:
            return self
        self._previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
        for s in self._previous:
            signal.signal(s, self._handle)
        self._rfd, self._wfd = os.pipe()
        os.set_blocking(self._wfd, False)
        self._old_wakeup = signal.set_wakeup_fd(self._wfd, warn_on_full_buffer=False)
        self._finished = threading.Event()
        threading.Thread(target=self._watch, args=(self._rfd, self._finished),
                         daemon=True, name="jaxgait-interrupt").start()  # fmt: skip
        return self

    def __exit__(self, *exc):
        if not self._installed:
            return False
        self._finished.set()
        signal.set_wakeup_fd(self._old_wakeup)
        os.close(self._wfd)  # the watchdog's read returns b"" and it ends
        for s, h in self._previous.items():
            signal.signal(s, h)
        return False


def _warning_line(cmd):
    def show(message, category, filename, lineno, file=None, line=None):
        print(f"jaxgait {cmd}: warning: {message}", file=sys.stderr, flush=True)

    return show


def main(argv=None) -> int:
    """Run `jaxgait` with `argv` (default: sys.argv[1:]); returns the exit code."""
    with _Interrupt() as interrupt:
        try:
            args = parser().parse_args(argv)
            interrupt.cmd = args.cmd
            if args.cmd == "study":
                interrupt.hint = "; run the same command again to resume"
            with warnings.catch_warnings():
                warnings.showwarning = _warning_line(args.cmd)
                return _COMMANDS[args.cmd](args)
        except KeyboardInterrupt:  # raised by other means than our signal handler
            interrupt.message()
            return EXIT_INTERRUPTED
        except UsageError as e:
            who = f"jaxgait {interrupt.cmd}" if interrupt.cmd else "jaxgait"
            print(f"{who}: {e}", file=sys.stderr)
            return EXIT_USAGE
