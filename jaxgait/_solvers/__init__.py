"""Solvers over gaits: the batched Nelder-Mead (`simplex`), the exact-constraint
solve with its KKT certificate (`exact`) and the optimum's sensitivities
(`sensitivity`). docs/nelder_mead.md, docs/exact.md."""

from .exact import KKT_TOL as KKT_TOL
from .exact import ExactResult as ExactResult
from .exact import from_knee_coordinates as from_knee_coordinates
from .exact import solve_exact as solve_exact
from .exact import to_knee_coordinates as to_knee_coordinates
from .sensitivity import Sensitivities as Sensitivities
from .sensitivity import body_masses as body_masses
from .sensitivity import precompile_exact as precompile_exact
from .sensitivity import sensitivities as sensitivities
from .simplex import RESULT_MESSAGES as RESULT_MESSAGES
from .simplex import NelderMeadResult as NelderMeadResult
from .simplex import initial_simplex as initial_simplex
from .simplex import nelder_mead as nelder_mead
