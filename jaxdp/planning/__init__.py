"""Anti-sway trajectory planning by dynamic programming (Section III of the seed paper).

`nominal`: the quintic (5OP) the planners start from; `linearize`: A_k, B_k along a
trajectory (eq. 35 or the RK4 step's Jacobians); `lq`: the LQ pass, by the DP recursion of
eqs. 19-22 (`lq.riccati`) or in closed form (`lq.gramian`); `planner`: LNT, LCSI and the
iterated method behind `plan(maneuver, params, config)`, the jit boundary; `shaping`: the
input-shaping baseline (ZV, ZVD, EI and multi-mode shapers of the quintic); `models`: the
systems a plan is optimized for (one crane, an ensemble of parameter copies, a crane with its
parameter sensitivities); `robust`: one plan for a range of parameters, `plan_robust`.
"""

from .lq import SOLVERS as SOLVERS
from .lq import LQStep as LQStep
from .lq import PenaltyProblem as PenaltyProblem
from .lq.riccati import LQProblem as LQProblem
from .lq.riccati import LQSolution as LQSolution
from .lq.riccati import rollout_lq as rollout_lq
from .lq.riccati import solve_lq as solve_lq
from .nominal import quintic as quintic
from .planner import EFFORTS as EFFORTS
from .planner import METHODS as METHODS
from .planner import Plan as Plan
from .planner import PlannerConfig as PlannerConfig
from .planner import plan as plan
from .planner import plan_quintic as plan_quintic
from .robust import FORMS as FORMS
from .robust import PLACEMENTS as PLACEMENTS
from .robust import ParameterSamples as ParameterSamples
from .robust import RobustPlan as RobustPlan
from .robust import parameter_range as parameter_range
from .robust import plan_robust as plan_robust
