"""Several processes joined by `jax.distributed` give the results of one process.

Two Python processes on this machine, one CPU device each, join through a coordinator
on 127.0.0.1 (the recipe of docs/scaling.md, "Several hosts", with localhost for the
hosts) and run a batch of Nelder-Mead searches whose batch axis is sharded over the
global two-device mesh, then evaluate the results; a third process runs the same batch
alone. tests/_distributed_worker.py is the program all three run.
"""

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.slow  # the slow tier (make test-all)

ROOT = Path(__file__).resolve().parents[1]
WORKER = Path(__file__).with_name("_distributed_worker.py")
N_PROCS = 2
TIMEOUT_S = 300  # for the three together; a process left waiting on a dead peer is killed


def _free_port() -> int:
    """A TCP port nobody listens on now (the OS picks one for a socket bound to 0)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _run_all(folder: Path) -> tuple[dict, list[dict]]:
    """(the one-process result, the result of each of the joined processes), run at once."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    # the session's XLA_FLAGS (tests/conftest.py), and one CPU device per process
    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=1"
    env["XLA_FLAGS"] = flags.strip()
    address = f"127.0.0.1:{_free_port()}"
    jobs = {"one": []} | {f"rank{i}": [address, str(N_PROCS), str(i)] for i in range(N_PROCS)}
    procs = {}
    for name, args in jobs.items():
        cmd = [sys.executable, str(WORKER), str(folder / f"{name}.json"), *args]
        procs[name] = subprocess.Popen(cmd, env=env, cwd=folder, text=True,
                                       stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    logs, failed = {}, []
    deadline = time.monotonic() + TIMEOUT_S
    for name, p in procs.items():
        try:
            logs[name] = p.communicate(timeout=max(deadline - time.monotonic(), 1))
        except subprocess.TimeoutExpired:
            p.kill()
            logs[name] = p.communicate()
            failed.append(f"{name} timed out after {TIMEOUT_S} s")
            continue
        if p.returncode != 0:
            failed.append(f"{name} exited with {p.returncode}")
    if failed:
        tails = "\n".join(f"--- {n} stderr:\n{err[-3000:]}" for n, (_, err) in logs.items())
        pytest.fail("; ".join(failed) + "\n" + tails)
    read = lambda name: json.loads((folder / f"{name}.json").read_text())
    return read("one"), [read(f"rank{i}") for i in range(N_PROCS)]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    return _run_all(tmp_path_factory.mktemp("distributed"))


def test_the_batch_spans_both_processes(runs):
    one, ranks = runs
    assert one["processes"] == 1 and one["shards"] == 1 and one["fully_addressable"]
    B = len(one["f"])
    for out in ranks:
        assert out["processes"] == N_PROCS and out["devices"] == N_PROCS
        assert out["local_devices"] == 1 and out["shards"] == N_PROCS
        # each process holds its half of the searches, none the whole batch
        assert out["local_rows"] == B // N_PROCS and not out["fully_addressable"]


def test_searches_are_bit_identical(runs):
    one, ranks = runs
    for i, out in enumerate(ranks):
        for key in ("x", "f", "n_evals"):  # JSON keeps every bit of a float64
            assert out[key] == one[key], (i, key)
    assert len(set(one["n_evals"])) > 1 or len(set(one["f"])) > 1  # the searches differ


def test_evaluations_agree(runs):
    # each process evaluates its own half (a batch of B/2: a program compiled apart from
    # the one-process run's batch of B), so a value may round its last bit apart
    one, ranks = runs
    ref = np.array(one["criterion_global"])
    assert np.all(np.isfinite(ref))
    for out in ranks:
        np.testing.assert_array_max_ulp(np.array(out["criterion_local"]), ref, maxulp=1)


def test_evaluate_many_on_global_arrays(runs):
    one, ranks = runs
    # evaluate_many checks its inputs on the host (jaxgait/_gait/terms.py, check_inputs), which
    # skips arrays spread over several processes: this process cannot read the others' rows
    assert "global_error" not in ranks[0], ranks[0].get("global_error")
    ref = np.array(one["criterion_global"])
    for out in ranks:
        np.testing.assert_array_max_ulp(np.array(out["criterion_global"]), ref, maxulp=1)
