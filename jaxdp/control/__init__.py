"""Closing the loop: sway feedback on measured sway (`feedback`: TV-LQR gains with a state
cost along the plan, a 60 Hz sensor with noise and latency, the closed loop simulated on the
model)."""

from .feedback import ClosedLoop as ClosedLoop
from .feedback import FeedbackWeights as FeedbackWeights
from .feedback import Sensor as Sensor
from .feedback import loop_grid as loop_grid
from .feedback import run_closed_loop as run_closed_loop
from .feedback import tracking_gains as tracking_gains
