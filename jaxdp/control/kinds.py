"""The controllers by name, as the command line and the simulators choose them.

A `ControllerSpec` is two pure functions: ``prepare(maneuver, plan_us, plan_params) -> data``
computes what a controller needs once per case (the feedback's gains), and
``make(data, grid) -> Controller`` builds the controller on a loop's grid (cheap, traced inside
every tick). Both vmap over cases, which is how the MuJoCo and MJX executions
(`jaxdp.simulator.controlled`) run a batch of maneuvers with one compiled tick.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

from .. import validation
from ..integrate import simulate
from ..model.maneuvers import initial_state
from .feedback import FeedbackWeights, feedback, open_loop, tracking_gains
from .loop import Sensor
from .replan import ReplanConfig, replanning

__all__ = ["CONTROLLERS", "ControllerSpec", "controller_spec"]

#: The controllers by name: the plan as planned, TV-LQR sway feedback along it, replanning
#: at every tick with the payload estimate (model-predictive control).
CONTROLLERS = ("open-loop", "feedback", "mpc")


class ControllerSpec(NamedTuple):
    """A controller kind (see the module docstring)."""

    name: str
    prepare: Callable[..., Any]
    make: Callable[..., Any]


def controller_spec(kind: str, sensor: Sensor = Sensor(),
                    weights: FeedbackWeights = FeedbackWeights(),
                    replan: ReplanConfig = ReplanConfig()) -> ControllerSpec:
    """The `ControllerSpec` of `kind` (one of `CONTROLLERS`), its settings checked."""
    kind = validation.choice("controller", kind, CONTROLLERS)
    sensor = Sensor(*sensor).validate()
    if kind == "open-loop":
        return ControllerSpec(kind, lambda m, us, p: us, lambda us, grid: open_loop(us, grid))
    if kind == "feedback":
        weights = FeedbackWeights(*weights).validate()

        def prepare(m, us, p):
            h = m.tf / us.shape[0]
            xs = simulate(initial_state(m).astype(us.dtype), us, h, p)
            return us, tracking_gains(xs, us, h, p, weights), p

        return ControllerSpec(kind, prepare,
                              lambda d, grid: feedback(d[0], d[1], d[2], grid, True))
    replan = ReplanConfig(*replan).validate()
    return ControllerSpec(
        kind, lambda m, us, p: (m, us, p),
        lambda d, grid: replanning(d[1], d[0], d[2], grid, sensor, replan))
