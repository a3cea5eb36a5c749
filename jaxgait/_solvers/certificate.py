"""The KKT certificate of an exact solve's point (docs/exact.md, "The certificate").

At the solution u*, the binding set holds the constraints within `BINDING_TOL` (in their
scaled units) and the bounds met; the multipliers lambda >= 0 solve
min || grad C - J_B^T lambda || (non-negative least squares), and the KKT residual is that
norm over || grad C ||. Sensitivities of the optimum to a parameter theta follow from
the envelope theorem, dC*/dtheta = d/dtheta [C - lambda^T g] at fixed u*
(`jaxgait._solvers.sensitivity`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._gait.constraints import END_ROWS, IMPACT_ROWS, SSP_ROWS
from .knee import U_NAMES

KKT_TOL = 1e-6  # a gait is certified when its relative KKT residual is at most this
BINDING_TOL = 1e-6  # a scaled constraint within this of the margin is binding
AT_BOUND = 1e-9  # a variable within this of a bound is at it


class Certificate(NamedTuple):
    """What says whether an exact solve's point is a local optimum.

    feasible: the 2,001-sample check with each trace's refined minima
    (`jg.check_feasible`) passes; max_violation: its largest violation (scaled units, 0
    when feasible); kkt_residual: || grad C - J_B^T lambda || / || grad C || (relative;
    NaN when the certificate was skipped, `certify=False`); binding: the binding
    constraints, each (name, t/T or None for once-per-step rows, multiplier [J/m per
    scaled unit]), then the bounds met as ("bound:<name>", None, multiplier [J/m per
    unit of u]); binding_index (int array): the binding entries of the solve's
    constraint vector, and multipliers: theirs, in the same order (the bounds' are in
    `binding` alone: no model parameter moves a bound).
    """

    feasible: bool
    max_violation: float
    kkt_residual: float
    binding: list
    binding_index: np.ndarray
    multipliers: np.ndarray

    @property
    def certified(self) -> bool:
        """Feasible and kkt_residual <= `KKT_TOL`: a KKT point of the problem, whose
        criterion is a local optimum's."""
        return bool(self.feasible and self.kkt_residual <= KKT_TOL)


def _at_bounds(u, lo, hi):
    return np.flatnonzero(u - lo <= AT_BOUND), np.flatnonzero(hi - u <= AT_BOUND)


def kkt_certificate(grad, g, jac, lo, hi, u, tol=None):
    """(residual, binding index, lambda, bound index, bound multipliers) at u: lambda >= 0
    by non-negative least squares on the binding constraints and bounds."""
    from scipy.optimize import nnls

    binding = np.flatnonzero(g <= (BINDING_TOL if tol is None else tol))
    at_lo, at_hi = _at_bounds(u, lo, hi)
    cols = [jac[binding].T]
    eye = np.eye(u.size)
    cols += [eye[:, at_lo], -eye[:, at_hi]]
    A = np.concatenate(cols, axis=1)
    if A.shape[1] == 0:
        lam, res = np.zeros(0), float(np.linalg.norm(grad))
    else:
        # scale the columns (the rows' units differ): lambda_i = mu_i / |A_i|
        norm = np.maximum(np.linalg.norm(A, axis=0), 1e-300)
        mu, res = nnls(A / norm, grad, maxiter=50 * A.shape[1])
        lam = mu / norm
    rel = res / max(float(np.linalg.norm(grad)), 1e-300)
    nb = binding.size
    return rel, binding, lam[:nb], np.concatenate([at_lo, at_hi]), lam[nb:]


def free_residual(grad, jac, index, lam, u, lo, hi):
    """|| grad C - J_index^T lam || / || grad C || over the entries of u at no bound (a
    bound's multiplier takes up the rest): the stationarity of given multipliers."""
    at_lo, at_hi = _at_bounds(u, lo, hi)
    free = np.setdiff1d(np.arange(u.size), np.concatenate([at_lo, at_hi]))
    r = (grad - jac[index].T @ lam)[free]
    return float(np.linalg.norm(r)) / max(float(np.linalg.norm(grad)), 1e-300)


_NAMES = {"ssp": [r.name for r in SSP_ROWS], "impact": [r.name for r in IMPACT_ROWS],
          "end": [r.name for r in END_ROWS], "geometry": ["hip_height"]}  # fmt: skip


def row_label(layout, n_ssp, s_all, i):
    """(name, t/T or None) of entry i of the solve's constraint vector (`layout`: its
    `_Layout`; n_ssp per-sample rows, the SSP rows then the drives' limits, at each of
    the times s_all)."""
    kind = str(layout.kind[i])
    names = layout.ssp_names if kind == "ssp" else _NAMES[kind]
    name = names[int(layout.row[i])]
    return name, (float(s_all[i // n_ssp]) if i < s_all.size * n_ssp else None)


def binding_list(layout, n_ssp, s_all, index, lam, bound_index, bound_lam):
    """`Certificate.binding`: (name, t/T or None, multiplier) per binding row, then
    ("bound:<name>", None, multiplier) per bound met."""
    out = [(*row_label(layout, n_ssp, s_all, i), float(m))
           for i, m in zip(index, lam, strict=True)]  # fmt: skip
    out += [(f"bound:{U_NAMES[j]}", None, float(m))
            for j, m in zip(bound_index, bound_lam, strict=True)]  # fmt: skip
    return out
