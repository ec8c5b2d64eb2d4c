"""jaxdp: differentiable, batchable dynamic-programming anti-sway planning for forestry cranes.

Reproduces and extends Jebellat & Sharf, "Trajectory Generation with Dynamic Programming for
End-Effector Sway Damping of Forestry Machine". The pipeline, one subpackage a stage:
`jaxdp.model` (the crane, eqs. 1-11) -> `jaxdp.planning` (the DP planners, Section III) ->
`jaxdp.metrics` and `jaxdp.limits` (plans judged on the nonlinear model) ->
`jaxdp.simulator` (MuJoCo/MJX, Section IV) -> `jaxdp.fleet` (many maneuvers) ->
`jaxdp.search` (the minimum maneuver time) -> `jaxdp.cli`; `jaxdp.cycle` holds the work
cycle's site (obstacles and signed distances), its global paths and its moves (`plan_cycle`).

The library never changes JAX's configuration: enable float64 in your entry point with
``jax.config.update("jax_enable_x64", True)`` if you want it.
"""

from ._version import __version__ as __version__
from .cycle.move import CycleMove as CycleMove
from .cycle.move import plan_cycle as plan_cycle
from .cycle.path import PathConfig as PathConfig
from .cycle.path import plan_path as plan_path
from .cycle.path import time_parameterize as time_parameterize
from .cycle.site import Site as Site
from .cycle.site import clearance as clearance
from .cycle.site import default_site as default_site
from .cycle.site import load_site as load_site
from .experimental import pallas_plan as _pallas_plan  # noqa: F401  (registers kernel="pallas")
from .fleet.batch import BatchResult as BatchResult
from .fleet.batch import plan_batch as plan_batch
from .fleet.scenarios import Scenarios as Scenarios
from .fleet.scenarios import grid_scenarios as grid_scenarios
from .fleet.scenarios import random_scenarios as random_scenarios
from .fleet.scenarios import stack_maneuvers as stack_maneuvers
from .integrate import simulate as simulate
from .limits import LimitReport as LimitReport
from .limits import SafetyBounds as SafetyBounds
from .limits import check_plan as check_plan
from .metrics import Check as Check
from .metrics import Metrics as Metrics
from .metrics import measure as measure
from .metrics import resimulate as resimulate
from .model.dynamics import dynamics as dynamics
from .model.maneuvers import MANEUVERS as MANEUVERS
from .model.maneuvers import Maneuver as Maneuver
from .model.maneuvers import maneuver as maneuver
from .model.params import CraneParams as CraneParams
from .planning.constrained import ALConfig as ALConfig
from .planning.constrained import ConstrainedPlan as ConstrainedPlan
from .planning.constrained import Constraints as Constraints
from .planning.constrained import Corridor as Corridor
from .planning.constrained import Waypoints as Waypoints
from .planning.constrained import corridor_along as corridor_along
from .planning.constrained import plan_constrained as plan_constrained
from .planning.constrained import waypoints_at as waypoints_at
from .planning.lq.riccati import LQProblem as LQProblem
from .planning.lq.riccati import LQSolution as LQSolution
from .planning.lq.riccati import rollout_lq as rollout_lq
from .planning.lq.riccati import solve_lq as solve_lq
from .planning.nominal import quintic as quintic
from .planning.planner import Plan as Plan
from .planning.planner import PlannerConfig as PlannerConfig
from .planning.planner import plan as plan
from .planning.planner import plan_quintic as plan_quintic
from .planning.robust import ParameterSamples as ParameterSamples
from .planning.robust import RobustPlan as RobustPlan
from .planning.robust import parameter_range as parameter_range
from .planning.robust import plan_robust as plan_robust
from .search.balance import plan_balanced as plan_balanced
from .search.grid import tf_grid as tf_grid
from .search.tf import SearchResult as SearchResult
from .search.tf import TFSearchSettings as TFSearchSettings
from .search.tf import search_tf as search_tf
from .search.tf import search_tf_batch as search_tf_batch
from .search.tf import time_bounds as time_bounds
from .validation import SettingError as SettingError
