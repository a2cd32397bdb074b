"""Parameter studies: MLCC searches over grids of arms, motions, bounds and controllers.

:func:`load_study` reads a study file (see :mod:`.spec` for the format), :func:`run_study`
runs its cells as tasks on Dask distributed (a ``LocalCluster`` or any scheduler), and
:func:`write_study_report` draws the heatmaps and the Markdown table.
"""

from .report import write_study_report
from .run import run_cell, run_study
from .spec import Study, load_study, study_from_configs, study_from_dict

__all__ = ["Study", "load_study", "run_cell", "run_study", "study_from_configs", "study_from_dict",
           "write_study_report"]
