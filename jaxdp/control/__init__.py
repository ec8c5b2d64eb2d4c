"""Closing the loop: controllers that execute a plan on measured sway.

* `loop`: the 60 Hz sensor (noise, latency), the `Controller` interface (init, tick) and the
  closed loop simulated on the model (`run_controller`).
* `feedback`: TV-LQR gains with a state cost along the plan (`tracking_gains`), the open-loop
  and feedback controllers.
* `estimate`: the payload estimated from the measured sway (a bank of candidate payloads with
  their sensitivities, Gauss-Newton from the best).
* `observer`: the sway's Kalman filter between the delayed samples.
* `replan`: receding-horizon replanning at every tick, warm-started, with the estimate and
  the filtered sway.
* `kinds`: the controllers by name ("open-loop", "feedback", "mpc"), as the command line and
  the MuJoCo execution (`jaxdp.simulator.controlled`) choose them.
"""

from .estimate import EstimatorConfig as EstimatorConfig
from .estimate import PayloadEstimate as PayloadEstimate
from .estimate import estimate_payload as estimate_payload
from .estimate import payload_estimator as payload_estimator
from .feedback import FeedbackWeights as FeedbackWeights
from .feedback import feedback as feedback
from .feedback import open_loop as open_loop
from .feedback import run_closed_loop as run_closed_loop
from .feedback import tracking_gains as tracking_gains
from .kinds import CONTROLLERS as CONTROLLERS
from .kinds import ControllerSpec as ControllerSpec
from .kinds import controller_spec as controller_spec
from .loop import ClosedLoop as ClosedLoop
from .loop import Controller as Controller
from .loop import LoopGrid as LoopGrid
from .loop import Sensor as Sensor
from .loop import grid_of as grid_of
from .loop import loop_grid as loop_grid
from .loop import run_controller as run_controller
from .replan import Replan as Replan
from .replan import ReplanConfig as ReplanConfig
from .replan import replan_tick as replan_tick
from .replan import replanning as replanning
