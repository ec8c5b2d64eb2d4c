"""jaxdp: differentiable, batchable dynamic-programming anti-sway planning for forestry cranes.

Reproduces and extends Jebellat & Sharf, "Trajectory Generation with Dynamic
Programming for End-Effector Sway Damping of Forestry Machine". The library
never changes JAX's configuration: enable float64 in your entry point with
``jax.config.update("jax_enable_x64", True)`` if you want it.
"""

from .crane.dynamics import dynamics as dynamics
from .crane.params import CraneParams as CraneParams
from .limits import LimitReport as LimitReport
from .limits import SafetyBounds as SafetyBounds
from .limits import check_plan as check_plan
from .lqr import LQProblem as LQProblem
from .lqr import LQSolution as LQSolution
from .lqr import rollout_lq as rollout_lq
from .lqr import solve_lq as solve_lq
from .maneuvers import MANEUVERS as MANEUVERS
from .maneuvers import Maneuver as Maneuver
from .maneuvers import maneuver as maneuver
from .metrics import Metrics as Metrics
from .metrics import evaluate as evaluate
from .nominal import quintic as quintic
from .planner import Plan as Plan
from .planner import PlannerConfig as PlannerConfig
from .planner import plan as plan
from .planner import plan_quintic as plan_quintic
from .sim import simulate as simulate
from .tfsearch import SearchResult as SearchResult
from .tfsearch import TFSearchSettings as TFSearchSettings
from .tfsearch import search_tf as search_tf
from .tfsearch import search_tf_batch as search_tf_batch
from .tfsearch import tf_grid as tf_grid
from .tfsearch import time_bounds as time_bounds

__version__ = "0.1.0"
