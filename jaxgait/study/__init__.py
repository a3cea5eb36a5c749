"""The study layer (an edge): configs, the batched sweep with checkpoints, reports, CLI.

The numerical core (jaxgait's private modules) never imports this package.
"""

from .config import StudyConfig as StudyConfig
from .config import load_config as load_config
from .errors import ConfigError as ConfigError
from .errors import StudyError as StudyError
