"""A prescribed step length (`Constraints.step_length`, `solve_exact(step_length=...)`):
two once-per-step rows of the constraint table, off by default; the exact solve meets
them to STEP_TOL and certifies the optimum; a constrained optimum is never below the free
one and equals it where the prescribed length is the free optimum's; the envelope
sensitivity dC*/dL0 against re-solved central differences."""

import numpy as np
import pytest

import jaxgait as jg
from jaxgait._gait.constraints import STEP_SCALE

CK, OFF = jg.hydroid("ck"), jg.hydroid_actuators(False)
V = 1.0


def _start():
    return np.asarray(jg.initial_params(CK, V, False, "paper"))


def test_rows_are_off_by_default_and_hold_at_the_gaits_own_length():
    p = _start()
    L = V * p[15]
    rows = [jg.END_CONSTRAINTS.index(n) for n in ("step_length_min", "step_length_max")]
    free = jg.evaluate(CK, OFF, p, V, 33, "paper", traces=False)
    same = jg.evaluate(CK, OFF, p, V, 33, jg.constraint_set("paper", step_length=L), traces=False)
    for name in ("criterion", "penalized", "max_violation"):
        assert float(getattr(same, name)) == float(getattr(free, name)), name
    assert bool(same.feasible) and bool(free.feasible)
    np.testing.assert_allclose(np.asarray(same.end_psi)[rows], jg.STEP_TOL, atol=1e-12)


def test_a_step_too_long_is_infeasible_and_penalised_by_its_excess():
    p = _start()
    L, d = V * p[15], 1e-3
    ev = jg.evaluate(CK, OFF, p, V, 33, jg.constraint_set("paper", step_length=L + d),
                     traces=False)  # fmt: skip
    free = jg.evaluate(CK, OFF, p, V, 33, "paper", traces=False)
    assert not bool(ev.feasible)
    c = L - (L + d - jg.STEP_TOL)  # the violated row's value [m]
    np.testing.assert_allclose(float(ev.max_violation), -c / STEP_SCALE, rtol=1e-9)
    pen = 1e6 * (np.exp(-2 * c) - 1) * p[15] / L  # K (exp(|c| - c) - 1) T / L
    np.testing.assert_allclose(float(ev.penalized - free.penalized), pen, rtol=1e-9)


@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf"), "0.5", True])
def test_bad_step_lengths_are_named(bad):
    with pytest.raises(ValueError, match="step_length"):
        jg.solve_exact(CK, OFF, _start(), V, "paper", step_length=bad)
    if not isinstance(bad, str | bool):
        with pytest.raises(ValueError, match="step_length"):
            jg.constraint_set("paper", step_length=bad)


def test_exact_solve_meets_the_step_length_and_never_beats_the_free_optimum():
    p = _start()
    free = jg.solve_exact(CK, OFF, p, V, "paper")
    assert free.certified
    L0 = 0.45
    q = p.copy()
    q[15] = L0 / V
    res = jg.solve_exact(CK, OFF, q, V, "paper", step_length=L0)
    assert res.certified
    assert abs(V * res.p[15] - L0) <= jg.STEP_TOL * (1 + 1e-6)
    assert res.criterion >= free.criterion * (1 - 1e-9)  # a constraint more never helps
    # the free optimum's own length prescribed: the same optimum
    L_free = V * free.p[15]
    again = jg.solve_exact(CK, OFF, free.p, V, "paper", step_length=L_free)
    np.testing.assert_allclose(again.criterion, free.criterion, rtol=1e-6)
    assert np.isnan(jg.sensitivities(CK, OFF, free, V, "paper").step_length)
    assert np.isfinite(jg.sensitivities(CK, OFF, res, V, "paper", step_length=L0).step_length)


@pytest.mark.slow
def test_the_step_length_sensitivity_matches_re_solved_differences():
    p = _start()
    L0, h = 0.45, 0.005
    q = p.copy()
    q[15] = L0 / V
    res = jg.solve_exact(CK, OFF, q, V, "paper", step_length=L0)
    dC = jg.sensitivities(CK, OFF, res, V, "paper", step_length=L0).step_length
    c = [jg.solve_exact(CK, OFF, res.p, V, "paper", step_length=L0 + s * h).criterion
         for s in (-1, 1)]  # fmt: skip
    np.testing.assert_allclose(dC, (c[1] - c[0]) / (2 * h), rtol=2e-3)
