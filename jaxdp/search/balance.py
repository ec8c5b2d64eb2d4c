"""Balanced robust plans: the sample weights moved toward the samples a plan serves worst.

A robust plan penalizes its samples' terminal errors weighted by a quadrature of the range
(`jaxdp.planning.robust.parameter_range`), which asks for a small mean over the range, not a
small worst case: Gauss-Lobatto's weights give the range's ends little, and a plan within the
actuator limits, which cannot serve every payload at once, then leaves most at an end.
`plan_balanced` plans, measures what the plan leaves on each sample's crane over the quintic's
(`jaxdp.metrics.sample_residuals`), reweights the samples by it
(`jaxdp.planning.robust.balance`: omega_s <- omega_s (r_s / mean r)^power) and plans again, a
step toward the plan whose worst sample is least. On maneuvers A, B, C at the paper's 3.5 s
within the actuator limits (`plan_constrained`, 5 Lobatto samples over 250-1500 kg) one round
took the worst residual over the range from 1.6-2.4 % of the quintic's (at 250 kg) to at most
1 % (experiments/robust_within_limits.py has the figures).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from .. import validation
from ..metrics import Check, sample_residuals
from ..model.maneuvers import Maneuver
from ..planning.constrained import ALConfig
from ..planning.robust import ParameterSamples, balance

__all__ = ["BALANCED_AL", "plan_balanced"]

#: The augmented Lagrangian for a balanced plan within the limits (`plan_constrained`'s `al`):
#: 20 multiplier updates, where the default 14 left B's balanced robust plan at 3.5 s 0.6 %
#: over a limit (experiments/robust_within_limits.py).
BALANCED_AL = ALConfig(outer=20)


def plan_balanced(planner: Callable[[ParameterSamples], Any], maneuver: Maneuver,
                  samples: ParameterSamples, rounds: int = 1, power: float = 1.0,
                  check: Check = Check()) -> tuple[Any, ParameterSamples]:
    """A robust plan made again with its samples reweighted toward the worst served (the
    module docstring), `rounds` times.

    Args:
      planner: samples -> a plan: a `RobustPlan` or `Plan` (its `us`) or a
        `ConstrainedPlan` (its `plan.us`), e.g.
        ``lambda s: plan_constrained(m, params, config, al=BALANCED_AL, samples=s)``.
      maneuver: the maneuver the planner plans (for the measure).
      samples: the first round's samples (`jaxdp.parameter_range`).
      rounds: reweightings (>= 0; 0: the planner's plan as it is).
      power: the reweighting's exponent (>= 0).
      check: the measure's integration (`jaxdp.metrics.Check`).

    Returns:
      (the last round's plan, the samples it was made with). Each round is judged by the
      caller: a constrained plan's `feasible`, say, may differ from round to round.
    """
    validation.integer("rounds", rounds, 0)
    validation.number("power", power, at_least=0)
    result = planner(samples)
    for _ in range(rounds):
        us = result.plan.us if hasattr(result, "plan") else result.us
        samples = balance(samples, sample_residuals(us, maneuver, samples, check), power)
        result = planner(samples)
    return result, samples
