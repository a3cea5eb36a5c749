"""`make bench`: every benchmark, one after the other, each printing its own table."""

import runpy
import sys
from pathlib import Path

HERE = Path(__file__).parent
for name in ("bench_dynamics.py", "bench_criterion.py", "bench_nelder_mead.py"):
    print(f"\n===== {name} =====", flush=True)
    sys.argv = [str(HERE / name)]
    runpy.run_path(str(HERE / name), run_name="__main__")
