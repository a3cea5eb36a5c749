"""Results of a study: the public face of the study's results layer.

The layer is split by what it does; this module re-exports its public names, so
``from jaxgait.study import report`` keeps working:

* `records`    — `GaitRecord`, the typed record of one optimised problem (from / to the
  dicts of gaits.json), the selections (`main_records`, `find_record`), re-evaluation
  (`evaluate_record`, `swing_foot_heights`);
* `summary`    — `summarize` (the key numbers beside the published ones, docs/model.md §8, with
  convergence, bands and the dominance check) and `format_summary`;
* `io`         — `atomic_write` (every file of the package goes through it), `load_results`,
  `write_results` (gaits.json, summary.csv, figures, report.md);
* `figures`    — the report's figures (`FIGURES`), drawn with `jaxgait.plots`;
* `markdown`, `discussion` — report.md's text.

`write_results(out_dir, records, run_info)` is called by the sweep when it ends;
`load_results(out_dir)` and `summarize(records)` serve ``jaxgait show`` and notebooks.
"""

from __future__ import annotations

from .figures import FIGURE_SAMPLES as FIGURE_SAMPLES
from .figures import FIGURES as FIGURES
from .io import CSV_COLUMNS as CSV_COLUMNS
from .io import atomic_write as atomic_write
from .io import find_results as find_results
from .io import load_results as load_results
from .io import write_results as write_results
from .markdown import STUDY_QUOTED_MASS as STUDY_QUOTED_MASS
from .markdown import TOTAL_MASS as TOTAL_MASS
from .records import SERIES as SERIES
from .records import SETS as SETS
from .records import GaitRecord as GaitRecord
from .records import Spread as Spread
from .records import evaluate_record as evaluate_record
from .records import find_record as find_record
from .records import main_records as main_records
from .records import swing_foot_heights as swing_foot_heights
from .summary import dominance as dominance
from .summary import format_summary as format_summary
from .summary import summarize as summarize

__all__ = [
    "TOTAL_MASS",
    "STUDY_QUOTED_MASS",
    "CSV_COLUMNS",
    "FIGURES",
    "FIGURE_SAMPLES",
    "SERIES",
    "SETS",
    "GaitRecord",
    "Spread",
    "atomic_write",
    "find_results",
    "write_results",
    "load_results",
    "summarize",
    "format_summary",
    "dominance",
    "find_record",
    "evaluate_record",
    "swing_foot_heights",
    "main_records",
]
