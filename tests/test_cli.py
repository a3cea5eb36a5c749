"""The command line: help with units and defaults and no JAX, one-line errors (exit 2)
before any work, one line and exit 130 on SIGINT / SIGTERM, `show`'s summary, the
results-folder lock, and one `optimize` run end to end (exit 3: not converged)."""

import fcntl
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import jaxgait_cli
from jaxgait.cli import main
from jaxgait.study.config import parse_config
from jaxgait.study.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT))

ONE = """
[study]
name = "one"
knees = ["ck"]
coulomb = [true]
constraints = ["physical"]
speeds = [1.0]
starts = 1

[search]
n_samples = 5
"""

# the cheapest search that runs every stage of the global search (one lineage: never
# "converged"); n_samples, batch and lanes are those of sweeps/tiny.toml, so
# that the compiled programs (the search, the final check) come from the session's cache;
# the exact stage (refine, on by default) is run end to end by tests/test_install.py
TINY_SEARCH = """
[search]
n_samples = 5
max_evals = 60
restart_evals = 30
lineages = 2
restart_rounds = 1
cross_rounds = 0
lanes = 2
batch = 2
refine = false
"""


def _python(code, timeout=120, **kw):
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=ENV, cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout, **kw)  # fmt: skip


def _records():
    recs = []
    for knee in ("ck", "rk"):
        r = 0.0 if knee == "ck" else 0.05
        for coulomb in (False, True):
            for v in (0.5, 1.0):
                recs.append({
                    "knee": knee, "r1": r, "r2": r, "coulomb": coulomb,
                    "constraints": "physical", "speed": v, "p": [0.1] * 16,
                    "criterion": 70.0 + 10 * coulomb + v, "penalized": 70.0 + 10 * coulomb + v,
                    "cost_of_transport": 0.16, "feasible": True, "converged": True,
                    "source": "multistart",
                })  # fmt: skip
    return recs


@pytest.fixture
def study_folder(tmp_path):
    out = tmp_path / "study"
    out.mkdir()
    run = {"finished": "2026-12-16T16:00:00", "wall_time_s": 12.3}
    (out / "gaits.json").write_text(json.dumps({"run": run, "records": _records()}))
    return out


# --------------------------------------------------------------------------------------
# help


def test_help_imports_no_jax():
    r = _python("""
        import sys, jaxgait_cli
        for argv in (["--help"], ["study", "--help"], ["optimize", "--help"], ["show", "-h"]):
            try:
                jaxgait_cli.main(argv)
            except SystemExit as e:
                assert e.code == 0, (argv, e.code)
        assert "jax" not in sys.modules, sorted(m for m in sys.modules if "jax" in m)
    """)
    assert r.returncode == 0, r.stderr
    for word in ("study", "optimize", "show", "exit codes"):
        assert word in r.stdout
    r = subprocess.run([sys.executable, "-m", "jaxgait_cli", "--help"], env=ENV, cwd=ROOT,
                       capture_output=True, text=True, timeout=60)  # fmt: skip
    assert r.returncode == 0 and "usage: jaxgait" in r.stdout


def _subparsers():
    ap = jaxgait_cli.parser()
    (sub,) = [a for a in ap._actions if a.dest == "cmd"]
    return sub.choices


@pytest.mark.parametrize("cmd", ["study", "optimize", "show"])
def test_every_option_has_help_with_its_default(cmd):
    sp = _subparsers()[cmd]
    dests = {a.dest for a in sp._actions}
    assert "quiet" in dests
    for a in sp._actions:
        if a.dest == "help":
            continue
        assert a.help and len(a.help) > 10, a.dest
        if a.option_strings and a.dest not in ("quiet",):
            assert "default" in a.help, (cmd, a.dest, a.help)
    text = sp.format_help()
    if cmd == "optimize":
        for unit in ("in m,", "m/s"):
            assert unit in text
        for opt in ("--knee", "--r1", "--r2", "--starts", "--seed", "--constraints"):
            assert opt in text


# --------------------------------------------------------------------------------------
# one-line errors, exit 2, before any work


def _one_line_error(capsys, argv, *words):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    for w in words:
        assert w in err[0], (w, err[0])
    return err[0]


def test_output_that_is_a_file_or_cannot_be_made(tmp_path, capsys):
    f = tmp_path / "taken"
    f.write_text("x")
    cfg = tmp_path / "one.toml"
    cfg.write_text(ONE)
    _one_line_error(capsys, ["optimize", "--output", str(f)], "is an existing file")
    _one_line_error(capsys, ["optimize", "--output", str(f / "sub")], "cannot be created",
                    "is not a folder")  # fmt: skip
    _one_line_error(capsys, ["study", str(cfg), "--output", str(f)], "is an existing file")
    _one_line_error(capsys, ["optimize", "--output", ""], "--output is empty")
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    _one_line_error(capsys, ["optimize", "--output", str(tmp_path / "dangling")], "broken")
    (tmp_path / "study").mkdir()
    (tmp_path / "study" / "gaits.json").write_text("{}")
    _one_line_error(capsys, ["optimize", "--output", str(tmp_path / "study")], "holds a study's")
    cfg.write_text(ONE.replace('name = "one"', f'output = "{f / "sub"}"'))
    _one_line_error(capsys, ["study", str(cfg)], "study.output of", "cannot be created")


@pytest.mark.parametrize(
    "text, words",
    [
        ("", ["no [study] table"]),
        ("# nothing but a comment\n", ["no [study] table"]),
        ("[search]\nn_samples = 5\n", ["no [study] table"]),
        ("[study]\n", ["no [study] table"]),
        ("[study]\nspeedz = [1.0]\n", ["study.speedz", "unknown key"]),
        ("[study]\nstarts = 0\n", ["study.starts = 0", ">= 1"]),
        ('[study]\nknees = ["ck"]\nr1 = 0.1\n', ["study.r1 = 0.1", "knees = ['ck']"]),
        ('[study]\nradii = [[0.0, 0.05]]\nknees = ["ck"]\n', ["study.knees", "radii"]),
        ("[study]\nradii = []\n", ["study.radii = []", "non-empty"]),
        ("[study]\nspeeds = { start = 0.2, stop = 1.4, step = 1e-7 }\n", ["at most 1000"]),
        ("[study\n", ["not valid TOML"]),
    ],
)
def test_config_edge_cases_exit_2(tmp_path, capsys, text, words):
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    _one_line_error(capsys, ["study", str(cfg), "--output", str(tmp_path / "out")],
                    "bad configuration", *words)  # fmt: skip
    assert not (tmp_path / "out").exists()


def test_config_cross_checks_keep_valid_files():
    cfg = parse_config({"study": {"radii": [[0.0, 0.0], [0.05, 0.1]], "speeds": [1.0]}})
    assert cfg.radii == ((0.0, 0.0), (0.05, 0.1))
    assert parse_config({"study": {"knees": ["ck", "rk"], "r1": 0.1}}).r1 == 0.1
    with pytest.raises(ConfigError, match=r"search\.n_samples"):  # key errors come first
        parse_config({"search": {"n_samples": 32}})


@pytest.mark.parametrize(
    "argv, words",
    [
        (["optimize", "--knee", "ck", "--r1", "0.1"], ["--r1 0.1", "--knee rk"]),
        (["optimize", "--r2", "0.1"], ["--r2 0.1", "rolling knees only"]),
        (["optimize", "--knee", "rk", "--r1", "0.5"], ["--r1 0.5: must be <= 0.3"]),
        (["optimize", "--speed", "6"], ["--speed 6.0: must be <= 5"]),
        (["optimize", "--search", "/nonexistent.toml"], ["--search", "cannot read"]),
    ],
)
def test_optimize_argument_errors(tmp_path, capsys, argv, words):
    _one_line_error(capsys, argv + ["--output", str(tmp_path / "o")], *words)
    assert not (tmp_path / "o").exists()


def test_optimize_search_file_errors(tmp_path, capsys):
    s = tmp_path / "s.toml"
    s.write_text("[study]\nname = 'x'\n")
    _one_line_error(capsys, ["optimize", "--search", str(s)], "has no [search] table")
    s.write_text("[search]\nmax_evals = 0\n")
    _one_line_error(capsys, ["optimize", "--search", str(s)], "search.max_evals = 0")


def test_argparse_errors_exit_2(capsys):
    for argv in (["optimize", "--speed", "-1"], ["optimize", "--starts", "0"],
                 ["optimize", "--coulomb", "maybe"], ["frobnicate"]):  # fmt: skip
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 2
    assert "expected a number > 0, got '-1'" in capsys.readouterr().err


def test_show_missing_or_empty_folder(tmp_path, capsys):
    _one_line_error(capsys, ["show", str(tmp_path / "nothing")], "does not exist")
    _one_line_error(capsys, ["show", str(tmp_path)], "holds no results")
    (tmp_path / "checkpoint.npz").write_bytes(b"")
    _one_line_error(capsys, ["show", str(tmp_path)], "holds only a checkpoint")
    (tmp_path / "checkpoint.npz").unlink()
    (tmp_path / "f").write_text("")
    _one_line_error(capsys, ["show", str(tmp_path / "f")], "is a file")
    (tmp_path / "gaits.json").write_text("{not json")
    _one_line_error(capsys, ["show", str(tmp_path), "--quiet"], "not valid JSON")


def test_errors_and_status_lines_come_before_jax(tmp_path):
    """Argument errors need no JAX, and each command's first line is printed before it
    is imported (the work is replaced by a stand-in that reports what was loaded)."""
    cfg = tmp_path / "one.toml"
    cfg.write_text(ONE)
    r = _python(f"""
        import sys, types, jaxgait_cli
        assert jaxgait_cli.main(["optimize", "--output", {str(cfg)!r}]) == 2
        assert jaxgait_cli.main(["study", {str(tmp_path / "none.toml")!r}]) == 2
        fake = types.ModuleType("jaxgait_cli._commands")
        def work(*args):
            print("WORK jax loaded:", "jax" in sys.modules, file=sys.stderr)
            return 0
        fake.study = fake.optimize = work
        sys.modules["jaxgait_cli._commands"] = fake
        assert jaxgait_cli.main(["optimize", "--output", {str(tmp_path / "o")!r}]) == 0
        assert jaxgait_cli.main(["study", {str(cfg)!r}, "--output", {str(tmp_path / "s")!r}]) == 0
        assert jaxgait_cli.main(["study", {str(cfg)!r}, "--quiet"]) == 0
        assert "jax" not in sys.modules
    """)
    assert r.returncode == 0, r.stderr
    lines = r.stderr.splitlines()
    assert "is an existing file" in lines[0] and "does not exist" in lines[1]
    assert lines[2].startswith("jaxgait optimize: CK at 1 m/s, Coulomb on, physical")
    assert "compiling the search for 1 problem x 48 starts" in lines[2]
    assert lines[3] == "WORK jax loaded: False"
    assert lines[4].startswith("jaxgait study: ") and "1 problem x 1 start" in lines[4]
    assert lines[5:] == ["WORK jax loaded: False"] * 2  # --quiet: no status line


# --------------------------------------------------------------------------------------
# show


def test_show_prints_the_summary_table(study_folder, capsys):
    assert main(["show", str(study_folder), "--quiet"]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    assert "cost of transport near 1 m/s" in out and "CK, Coulomb off" in out
    assert "RK saving" in out and "full report" in out
    assert "null" not in out and "{" not in out


def test_show_reads_an_optimize_gait(tmp_path, capsys):
    rec = {**_records()[3], "n_agree": 2, "n_lineages": 6, "converged": False}
    (tmp_path / "gait.json").write_text(json.dumps(rec))
    assert main(["show", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("CK at 1 m/s, Coulomb on, physical constraints")
    assert "criterion          81.00 J/m" in out and "converged          NO (2 of 6" in out


# --------------------------------------------------------------------------------------
# the study cannot run as asked: one line, exit 2


def test_truncated_checkpoint_exits_2_naming_it(tmp_path, capsys):
    cfg = tmp_path / "one.toml"
    cfg.write_text(ONE)
    out = tmp_path / "out"
    out.mkdir()
    ckpt = out / "checkpoint.npz"
    ckpt.write_bytes(b"PK\x03\x04 truncated")
    err = _one_line_error(capsys, ["study", str(cfg), "--output", str(out), "--quiet"],
                          str(ckpt), "--fresh")  # fmt: skip
    assert "Traceback" not in err


@pytest.fixture
def other_run(tmp_path):
    """Another process holding tmp_path/busy the way a jaxgait run does (flock on .lock,
    its pid inside)."""
    folder = tmp_path / "busy"
    folder.mkdir()
    code = f"""
        import fcntl, os, sys, time
        fd = os.open({str(folder / ".lock")!r}, os.O_RDWR | os.O_CREAT)
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        os.write(fd, f"{{os.getpid()}}\\n".encode())
        print("held", flush=True)
        time.sleep(300)
    """
    proc = subprocess.Popen([sys.executable, "-c", textwrap.dedent(code)],
                            stdout=subprocess.PIPE, text=True)  # fmt: skip
    assert proc.stdout.readline().strip() == "held"
    yield folder, proc
    proc.kill()
    proc.wait()
    proc.stdout.close()


def test_lock_names_the_holder_and_is_reentrant(other_run, tmp_path):
    from jaxgait.study.errors import StudyError
    from jaxgait.study.lock import hold

    folder, proc = other_run
    with pytest.raises(StudyError, match=rf"in use by another jaxgait run \(pid {proc.pid}\)"):
        with hold(folder):
            pass
    free = tmp_path / "free"
    with hold(free):
        with hold(free):  # the CLI and run_study both hold it: no conflict with itself
            assert (free / ".lock").read_text().strip() == str(os.getpid())
        fd = os.open(free / ".lock", os.O_RDWR)
        with pytest.raises(BlockingIOError):  # still held after the inner block
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        os.close(fd)
    r = _python(f"""
        import fcntl, os
        fd = os.open({str(free / ".lock")!r}, os.O_RDWR)
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    """)
    assert r.returncode == 0, r.stderr  # released
    proc.kill()
    proc.wait()
    with hold(folder):  # the kernel dropped the dead holder's lock; the stale file is harmless
        pass


def test_folder_in_use_exits_2(other_run, tmp_path, capsys):
    folder, proc = other_run
    cfg = tmp_path / "one.toml"
    cfg.write_text(ONE)
    _one_line_error(capsys, ["study", str(cfg), "--output", str(folder), "--quiet"],
                    f"pid {proc.pid}", "choose another --output")  # fmt: skip
    _one_line_error(capsys, ["optimize", "--output", str(folder), "--quiet"], f"pid {proc.pid}")


# --------------------------------------------------------------------------------------
# signals: one line, exit 130, every command


def _interrupt(argv, sig, wait_for, tmp_path, extra=0.0):
    log = tmp_path / "stderr.txt"
    with open(log, "w") as fh:
        proc = subprocess.Popen([sys.executable, "-m", "jaxgait_cli", *argv], env=ENV,
                                cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=fh)  # fmt: skip
    t0 = time.time()
    while wait_for not in log.read_text() and time.time() - t0 < 120:
        assert proc.poll() is None, log.read_text()
        time.sleep(0.05)
    time.sleep(extra)
    proc.send_signal(sig)
    proc.wait(timeout=120)
    err = log.read_text()
    assert proc.returncode == 130, err
    assert "Traceback" not in err, err
    return err.strip().splitlines()


def test_sigterm_ends_optimize_in_one_line(tmp_path):
    lines = _interrupt(["optimize", "--output", "o", "--starts", "1"], signal.SIGTERM,
                       "compiling the search", tmp_path, extra=3.0)  # fmt: skip
    assert lines[-1] == "jaxgait optimize: interrupted (SIGTERM)"


def test_sigterm_ends_study_in_one_line(tmp_path):
    (tmp_path / "one.toml").write_text(ONE)
    lines = _interrupt(["study", "one.toml", "--output", "s"], signal.SIGTERM,
                       "compiling the search", tmp_path, extra=3.0)  # fmt: skip
    assert lines[-1] == "jaxgait study: interrupted (SIGTERM); run the same command again to resume"


def test_sigint_ends_show_in_one_line(study_folder, tmp_path):
    lines = _interrupt(["show", str(study_folder)], signal.SIGINT, "loading JAX", tmp_path)
    assert lines[-1] == "jaxgait show: interrupted (SIGINT)"


def test_signal_inside_a_long_c_call_still_ends_in_one_line(tmp_path):
    """A signal that lands while the main thread is in a long call that releases the GIL
    and runs no Python (an XLA compilation; here a large matrix product): the watchdog
    prints the line and ends the process."""
    script = tmp_path / "slow.py"
    script.write_text(
        textwrap.dedent("""
        import sys, numpy as np, jaxgait_cli
        def slow(args):
            a = np.ones((8000, 8000))
            print("multiplying", file=sys.stderr, flush=True)
            a @ a
            return 0
        jaxgait_cli._COMMANDS["show"] = slow
        sys.exit(jaxgait_cli.main(["show", "."]))
    """)
    )
    log = tmp_path / "err.txt"
    with open(log, "w") as fh:
        proc = subprocess.Popen([sys.executable, str(script)], env=ENV, stderr=fh)
    while "multiplying" not in log.read_text():
        assert proc.poll() is None, log.read_text()
        time.sleep(0.05)
    time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=60)
    assert proc.returncode == 130
    assert log.read_text().strip().splitlines()[-1] == "jaxgait show: interrupted (SIGTERM)"


# --------------------------------------------------------------------------------------
# optimize, end to end (the one test that runs a search: about a minute of compilation)


@pytest.mark.slow
def test_optimize_writes_one_gait_and_says_not_converged(tmp_path):
    search = tmp_path / "tiny.toml"
    search.write_text(TINY_SEARCH)
    out = tmp_path / "o"
    r = subprocess.run([sys.executable, "-m", "jaxgait_cli", "optimize", "--knee", "rk",
                        "--speed", "1.5", "--starts", "1", "--search", str(search),
                        "--output", str(out)], env=ENV, cwd=ROOT, capture_output=True,
                       text=True, timeout=900)  # fmt: skip
    assert r.returncode == 3, r.stderr[-3000:]
    assert "Traceback" not in r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == "RK (r1 0.05 m, r2 0.05 m) at 1.5 m/s, Coulomb on, physical constraints"
    assert "J/m" in lines[1] and "cost of transport" in lines[2]
    assert lines[4].startswith("  converged          NO")
    assert "NOT CONVERGED:" in r.stderr
    assert (
        "warning: speed 1.5 m/s is outside the stored starting gaits' range 0.2-1.4 m/s: "
        "starting from the nearest entry (1.4 m/s)" in r.stderr
    )
    files = sorted(p.name for p in out.iterdir() if not p.name.startswith("."))
    assert files == ["gait.json", "gait.png"]
    rec = json.loads((out / "gait.json").read_text())
    assert rec["knee"] == "rk" and rec["speed"] == 1.5 and len(rec["p"]) == 16
    assert rec["converged"] is False and rec["n_samples"] == 5
