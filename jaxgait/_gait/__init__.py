"""One walking step and what it costs: the splines and cyclic closure (`step`), the
constraint table (`constraints`), the per-sample terms and penalties (`terms`), the
search objective (`search_objective`, `sample_sums`), feasibility on any grid (`feasibility`),
`evaluate` (`evaluation`), the energy the supply delivers (`supply`) and the stored
starting gaits (`initial`, `initial_table`).
docs/model.md 6-7, docs/gait.md."""

from .constraints import DRIVE_CONSTRAINTS as DRIVE_CONSTRAINTS
from .constraints import END_CONSTRAINTS as END_CONSTRAINTS
from .constraints import END_SCALE as END_SCALE
from .constraints import IMPACT_CONSTRAINTS as IMPACT_CONSTRAINTS
from .constraints import IMPACT_SCALE as IMPACT_SCALE
from .constraints import SSP_CONSTRAINTS as SSP_CONSTRAINTS
from .constraints import SSP_SCALE as SSP_SCALE
from .constraints import SSP_ZERO_AT_ENDS as SSP_ZERO_AT_ENDS
from .constraints import STEP_TOL as STEP_TOL
from .constraints import Constraints as Constraints
from .constraints import constraint_set as constraint_set
from .drive_traces import DriveTrace as DriveTrace
from .drive_traces import drive_traces as drive_traces
from .drive_traces import sample_constraints as sample_constraints
from .evaluation import Evaluation as Evaluation
from .evaluation import evaluate as evaluate
from .evaluation import evaluate_many as evaluate_many
from .feasibility import END_POINTS as END_POINTS
from .feasibility import check_feasible as check_feasible
from .initial import INITIAL_CONFIGS as INITIAL_CONFIGS
from .initial import INITIAL_SPEED_RANGE as INITIAL_SPEED_RANGE
from .initial import ExtrapolationWarning as ExtrapolationWarning
from .initial import initial_params as initial_params
from .search_objective import Objective as Objective
from .search_objective import objective as objective
from .search_objective import penalized as penalized
from .step import N_PARAMS as N_PARAMS
from .step import PARAM_LOWER as PARAM_LOWER
from .step import PARAM_NAMES as PARAM_NAMES
from .step import PARAM_UPPER as PARAM_UPPER
from .step import build_step as build_step
from .step import lobatto_nodes as lobatto_nodes
from .step import sample_step as sample_step
from .supply import Supply as Supply
from .supply import supply_energy as supply_energy
from .terms import CRITERIA as CRITERIA
from .terms import DEFAULT_SAMPLES as DEFAULT_SAMPLES
