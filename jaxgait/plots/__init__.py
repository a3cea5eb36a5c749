"""Figures of gaits and of speed / radius studies (matplotlib; an edge of the package).

``import jaxgait`` never imports this package (nor matplotlib); use
``from jaxgait import plots``. Every function draws with matplotlib's object API on the
Axes it is given (``ax=None`` creates a new figure) and returns that Axes, or the Figure
for multi-panel plots. Nothing is shown (no ``plt.show()``); `save` writes a PNG.

Units: lengths in m, time in s (or t/T, the normalised time), torques in N m,
criterion in J/m (energy lost per metre walked, docs/model.md §7).

The modules, by what they draw: `stick` (the stick diagram of one step), `gait` (its
torques, its constraint traces, the gait figure), `speed` (the study's figures over
speed, with its published values), `radius` (the radius study's map); `records` (the
study records as the figures read them) and `style` (colours, new Axes, `save`) serve
them.
"""

from .gait import FEAS_TOL as FEAS_TOL
from .gait import constraint_traces as constraint_traces
from .gait import gait_figure as gait_figure
from .gait import torque_profiles as torque_profiles
from .radius import radius_map as radius_map
from .speed import PUBLISHED_COST_OF_TRANSPORT as PUBLISHED_COST_OF_TRANSPORT
from .speed import PUBLISHED_COULOMB_RATIO as PUBLISHED_COULOMB_RATIO
from .speed import PUBLISHED_GRAVITY as PUBLISHED_GRAVITY
from .speed import PUBLISHED_MASS as PUBLISHED_MASS
from .speed import PUBLISHED_RK_SAVING as PUBLISHED_RK_SAVING
from .speed import PUBLISHED_SPEED as PUBLISHED_SPEED
from .speed import coulomb_ratio_vs_speed as coulomb_ratio_vs_speed
from .speed import criterion_vs_speed as criterion_vs_speed
from .speed import published_criterion as published_criterion
from .speed import rk_saving_vs_speed as rk_saving_vs_speed
from .stick import frame_indices as frame_indices
from .stick import stick_diagram as stick_diagram
from .stick import whole_body_com as whole_body_com
from .style import pyplot as _pyplot  # noqa: F401  (jaxgait/study/published_report.py)
from .style import save as save

__all__ = [
    "PUBLISHED_COST_OF_TRANSPORT",
    "PUBLISHED_MASS",
    "PUBLISHED_GRAVITY",
    "published_criterion",
    "stick_diagram",
    "torque_profiles",
    "constraint_traces",
    "criterion_vs_speed",
    "coulomb_ratio_vs_speed",
    "rk_saving_vs_speed",
    "radius_map",
    "gait_figure",
    "save",
    "frame_indices",
    "whole_body_com",
]
