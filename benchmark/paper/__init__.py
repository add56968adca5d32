"""The paper's benchmark in one place, and the example a new task copies.

- `tasks`: its tasks, straighten (Fig. 6) and wind (Fig. 7), with the paper's scores;
- `table`: its Table I and a run's conditions against it (the report's reference);
- `figures`: its plots of the rows and its showcase trial.

Its states are the L grid of `tsmrpm_bench.grid`, the default of every rope task, and its
config is configs/paper.toml. Importing the package registers its tasks.
"""

from tsmrpm_bench.paper.tasks import STRAIGHTEN, WIND, PaperScores, Straighten, Wind

__all__ = ["STRAIGHTEN", "WIND", "PaperScores", "Straighten", "Wind"]
