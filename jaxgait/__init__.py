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
`sensitivities`) run the model in array form (jaxgait/_runtime/form.py: a quarter of the
program, docs/dynamics.md) and are compiled without XLA's CPU fusion emitters, per
program (jaxgait/_runtime/jit.py): they compile in less time (a first exact solve 1.3x sooner,
benchmarks/bench_compile.py). Batched programs (under `jax.vmap` or the caller's
`jax.jit`, and the search's) keep XLA's defaults, which run a batch 1.7-2x as fast.
``JAXGAIT_ONE_GAIT_OPTIONS=0`` compiles everything with XLA's defaults.
"""

from ._runtime import env as _env  # sets XLA_FLAGS: first (XLA reads them when its backend starts)

# isort: split
import jax as _jax

if _env.X64:
    _jax.config.update("jax_enable_x64", True)

from ._model import DRIVE_BODIES as DRIVE_BODIES
from ._model import JOINTS as JOINTS
from ._model import POINTS as POINTS
from ._model import Actuators as Actuators
from ._model import Friction as Friction
from ._model import Impact as Impact
from ._model import LegIK as LegIK
from ._model import LinearDrive as LinearDrive
from ._model import Robot as Robot
from ._model import SSPWrench as SSPWrench
from ._model import check_drive as check_drive
from ._model import coriolis_forces as coriolis_forces
from ._model import drive_length as drive_length
from ._model import energy as energy
from ._model import generalized_forces as generalized_forces
from ._model import gravity_forces as gravity_forces
from ._model import hydroid as hydroid
from ._model import hydroid_actuators as hydroid_actuators
from ._model import impact as impact
from ._model import joint_angles as joint_angles
from ._model import joint_matrix as joint_matrix
from ._model import leg_inverse_geometry as leg_inverse_geometry
from ._model import mass_matrix as mass_matrix
from ._model import mirrored_drive as mirrored_drive
from ._model import moment_arms as moment_arms
from ._model import points as points
from ._model import relabel as relabel
from ._model import ssp_coordinates as ssp_coordinates
from ._model import ssp_inverse_dynamics as ssp_inverse_dynamics
from ._model import stack as stack

__version__ = "0.1.0"
from ._gait import CRITERIA as CRITERIA
from ._gait import DEFAULT_SAMPLES as DEFAULT_SAMPLES
from ._gait import DRIVE_CONSTRAINTS as DRIVE_CONSTRAINTS
from ._gait import END_CONSTRAINTS as END_CONSTRAINTS
from ._gait import END_POINTS as END_POINTS
from ._gait import END_SCALE as END_SCALE
from ._gait import IMPACT_CONSTRAINTS as IMPACT_CONSTRAINTS
from ._gait import IMPACT_SCALE as IMPACT_SCALE
from ._gait import INITIAL_CONFIGS as INITIAL_CONFIGS
from ._gait import INITIAL_SPEED_RANGE as INITIAL_SPEED_RANGE
from ._gait import N_PARAMS as N_PARAMS
from ._gait import PARAM_LOWER as PARAM_LOWER
from ._gait import PARAM_NAMES as PARAM_NAMES
from ._gait import PARAM_UPPER as PARAM_UPPER
from ._gait import SSP_CONSTRAINTS as SSP_CONSTRAINTS
from ._gait import SSP_SCALE as SSP_SCALE
from ._gait import SSP_ZERO_AT_ENDS as SSP_ZERO_AT_ENDS
from ._gait import STEP_TOL as STEP_TOL
from ._gait import Constraints as Constraints
from ._gait import DriveTrace as DriveTrace
from ._gait import Evaluation as Evaluation
from ._gait import ExtrapolationWarning as ExtrapolationWarning
from ._gait import Objective as Objective
from ._gait import Supply as Supply
from ._gait import build_step as build_step
from ._gait import check_feasible as check_feasible
from ._gait import constraint_set as constraint_set
from ._gait import drive_traces as drive_traces
from ._gait import evaluate as evaluate
from ._gait import evaluate_many as evaluate_many
from ._gait import initial_params as initial_params
from ._gait import lobatto_nodes as lobatto_nodes
from ._gait import objective as objective
from ._gait import penalized as penalized
from ._gait import sample_constraints as sample_constraints
from ._gait import sample_step as sample_step
from ._gait import supply_energy as supply_energy
from ._runtime import batch_mesh as batch_mesh
from ._runtime import enable_compilation_cache as enable_compilation_cache
from ._runtime import gather_batch as gather_batch
from ._runtime import shard_batch as shard_batch
from ._solvers import EXACT_RESULT_MESSAGES as EXACT_RESULT_MESSAGES
from ._solvers import KKT_TOL as KKT_TOL
from ._solvers import RESULT_MESSAGES as RESULT_MESSAGES
from ._solvers import Certificate as Certificate
from ._solvers import ExactResult as ExactResult
from ._solvers import ExactStats as ExactStats
from ._solvers import NelderMeadResult as NelderMeadResult
from ._solvers import Sensitivities as Sensitivities
from ._solvers import body_masses as body_masses
from ._solvers import from_knee_coordinates as from_knee_coordinates
from ._solvers import initial_simplex as initial_simplex
from ._solvers import nelder_mead as nelder_mead
from ._solvers import precompile_exact as precompile_exact
from ._solvers import sensitivities as sensitivities
from ._solvers import solve_exact as solve_exact
from ._solvers import to_knee_coordinates as to_knee_coordinates
