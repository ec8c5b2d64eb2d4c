"""The minimum maneuver time: the shortest tf whose plan is ok (within the actuator limits and
the sway and goal bounds, `jaxdp.limits`).

`tf`: the gradient-based search (forward-mode slopes of smooth surrogates, an optax step, a
polish on the true metrics), one maneuver (`search_tf`) or a batch (`search_tf_batch`);
`grid`: the brute-force grid that verifies it; `evaluate`: the minimum-time plans executed in
the simulator; `plots`: its figures. `balance`: robust plans whose sample weights are moved
toward the samples the plan serves worst (`plan_balanced`).
"""

from .evaluate import evaluate_tf_min as evaluate_tf_min
from .grid import GridResult as GridResult
from .grid import default_grid as default_grid
from .grid import grid_minimum as grid_minimum
from .grid import tf_grid as tf_grid
from .tf import OPTIMIZERS as OPTIMIZERS
from .tf import STATUS as STATUS
from .tf import SearchResult as SearchResult
from .tf import TFSearchSettings as TFSearchSettings
from .tf import TimeBounds as TimeBounds
from .tf import constraint_slopes as constraint_slopes
from .tf import search_tf as search_tf
from .tf import search_tf_batch as search_tf_batch
from .tf import smooth_tf_constraints as smooth_tf_constraints
from .tf import tf_constraints as tf_constraints
from .tf import time_bounds as time_bounds
