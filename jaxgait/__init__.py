"""jaxgait: energy-optimal walking gaits for planar bipeds, batched with JAX.

Importing jaxgait turns on JAX's float64 mode (`jax_enable_x64`), as the study's
numerics need it. To stay in float32, set the environment variable
``JAXGAIT_X64=0`` before the import (or call
``jax.config.update("jax_enable_x64", False)`` after it).

It also asks XLA's CPU compiler for 512-bit vectors (``--xla_cpu_prefer_vector_width=512``
appended to ``XLA_FLAGS``; the criterion's loops run ~2-3x faster on CPUs with AVX-512
and nothing changes on others, benchmarks/NOTES.md). XLA reads the flags when its CPU
backend starts, so this holds when jaxgait is imported before any JAX computation has
run; ``JAXGAIT_XLA_FLAGS=0`` leaves ``XLA_FLAGS`` alone, and a width the user set
there is kept.

The programs that evaluate one gait at a time (`evaluate`, `penalized` and
`check_feasible` called on concrete values, the exact solve's values and Jacobians,
`sensitivities`) run the model in array form (jaxgait/_form.py: a quarter of the
program, docs/dynamics.md) and are compiled without XLA's CPU fusion emitters, per
program (jaxgait/_jit.py): they compile in less time (a first exact solve 1.3x sooner,
benchmarks/bench_compile.py). Batched programs (under `jax.vmap` or the caller's
`jax.jit`, and the search's) keep XLA's defaults, which run a batch 1.7-2x as fast.
``JAXGAIT_ONE_GAIT_OPTIONS=0`` compiles everything with XLA's defaults.
"""

from . import _env  # sets XLA_FLAGS: first (XLA reads them when its backend starts)

# isort: split
import jax as _jax

if _env.X64:
    _jax.config.update("jax_enable_x64", True)

from ._dynamics import Impact as Impact
from ._dynamics import SSPWrench as SSPWrench
from ._dynamics import coriolis_forces as coriolis_forces
from ._dynamics import energy as energy
from ._dynamics import generalized_forces as generalized_forces
from ._dynamics import gravity_forces as gravity_forces
from ._dynamics import impact as impact
from ._dynamics import joint_angles as joint_angles
from ._dynamics import joint_matrix as joint_matrix
from ._dynamics import mass_matrix as mass_matrix
from ._dynamics import relabel as relabel
from ._kinematics import POINTS as POINTS
from ._kinematics import LegIK as LegIK
from ._kinematics import leg_inverse_geometry as leg_inverse_geometry
from ._kinematics import points as points
from ._kinematics import ssp_coordinates as ssp_coordinates
from ._robot import JOINTS as JOINTS
from ._robot import Actuators as Actuators
from ._robot import Robot as Robot
from ._robot import hydroid as hydroid
from ._robot import hydroid_actuators as hydroid_actuators
from ._robot import stack as stack
from ._ssp_kernel import ssp_inverse_dynamics as ssp_inverse_dynamics

__version__ = "0.1.0"
from ._cache import enable_compilation_cache as enable_compilation_cache
from ._constraints import END_CONSTRAINTS as END_CONSTRAINTS
from ._constraints import END_SCALE as END_SCALE
from ._constraints import IMPACT_CONSTRAINTS as IMPACT_CONSTRAINTS
from ._constraints import IMPACT_SCALE as IMPACT_SCALE
from ._constraints import SSP_CONSTRAINTS as SSP_CONSTRAINTS
from ._constraints import SSP_SCALE as SSP_SCALE
from ._constraints import SSP_ZERO_AT_ENDS as SSP_ZERO_AT_ENDS
from ._constraints import STEP_TOL as STEP_TOL
from ._constraints import Constraints as Constraints
from ._constraints import constraint_set as constraint_set
from ._criterion import END_POINTS as END_POINTS
from ._criterion import Evaluation as Evaluation
from ._criterion import check_feasible as check_feasible
from ._criterion import evaluate as evaluate
from ._criterion import evaluate_many as evaluate_many
from ._gait import N_PARAMS as N_PARAMS
from ._gait import PARAM_LOWER as PARAM_LOWER
from ._gait import PARAM_NAMES as PARAM_NAMES
from ._gait import PARAM_UPPER as PARAM_UPPER
from ._gait import build_step as build_step
from ._gait import lobatto_nodes as lobatto_nodes
from ._gait import sample_step as sample_step
from ._initial import INITIAL_CONFIGS as INITIAL_CONFIGS
from ._initial import INITIAL_SPEED_RANGE as INITIAL_SPEED_RANGE
from ._initial import ExtrapolationWarning as ExtrapolationWarning
from ._initial import initial_params as initial_params
from ._kkt import KKT_TOL as KKT_TOL
from ._kkt import ExactResult as ExactResult
from ._kkt import from_knee_coordinates as from_knee_coordinates
from ._kkt import solve_exact as solve_exact
from ._kkt import to_knee_coordinates as to_knee_coordinates
from ._nelder_mead import RESULT_MESSAGES as RESULT_MESSAGES
from ._nelder_mead import NelderMeadResult as NelderMeadResult
from ._nelder_mead import initial_simplex as initial_simplex
from ._nelder_mead import nelder_mead as nelder_mead
from ._objective import Objective as Objective
from ._objective import objective as objective
from ._objective import penalized as penalized
from ._sensitivity import Sensitivities as Sensitivities
from ._sensitivity import body_masses as body_masses
from ._sensitivity import precompile_exact as precompile_exact
from ._sensitivity import sensitivities as sensitivities
from ._sharding import batch_mesh as batch_mesh
from ._sharding import gather_batch as gather_batch
from ._sharding import shard_batch as shard_batch
from ._terms import DEFAULT_SAMPLES as DEFAULT_SAMPLES
