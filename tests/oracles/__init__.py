"""Test oracles: second implementations of jaxgait's computations, written from
docs/model.md and sharing no code with jaxgait (tests compare jaxgait with them; the
benchmarks time the NumPy ones as their baselines).

* `lagrangian`: the dynamics by JAX autodiff of L = T - V, dense linear solves;
* `numpy_reference`: the SSP inverse dynamics in plain NumPy, one state at a time;
* `numpy_criterion`: the whole gait criterion in plain NumPy, one gait at a time.

Tests import them as ``from oracles import numpy_criterion`` (pytest puts tests/ on
sys.path); the benchmarks put tests/ on sys.path first.
"""
