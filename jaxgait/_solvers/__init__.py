"""Solvers over gaits: the batched Nelder-Mead (`simplex`), the exact-constraint solve
(`exact`, in the knee coordinates of `knee`, growing its grid where traces `dips`) with
its KKT certificate (`certificate`), and the optimum's sensitivities (`sensitivity`).
docs/nelder_mead.md, docs/exact.md."""

from .certificate import KKT_TOL as KKT_TOL
from .certificate import Certificate as Certificate
from .exact import EXACT_RESULT_MESSAGES as EXACT_RESULT_MESSAGES
from .exact import ExactResult as ExactResult
from .exact import ExactStats as ExactStats
from .exact import solve_exact as solve_exact
from .knee import from_knee_coordinates as from_knee_coordinates
from .knee import to_knee_coordinates as to_knee_coordinates
from .sensitivity import Sensitivities as Sensitivities
from .sensitivity import body_masses as body_masses
from .sensitivity import precompile_exact as precompile_exact
from .sensitivity import sensitivities as sensitivities
from .simplex import RESULT_MESSAGES as RESULT_MESSAGES
from .simplex import NelderMeadResult as NelderMeadResult
from .simplex import initial_simplex as initial_simplex
from .simplex import nelder_mead as nelder_mead
