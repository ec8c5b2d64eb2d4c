"""The forwarder crane and grapple model (Section II of the seed paper)."""

from .dynamics import dynamics as dynamics
from .dynamics import sway_accelerations as sway_accelerations
from .kinematics import boom_tip_position as boom_tip_position
from .kinematics import boom_tip_velocity_acceleration as boom_tip_velocity_acceleration
from .kinematics import dh_chain as dh_chain
from .kinematics import grapple_positions as grapple_positions
from .params import CraneParams as CraneParams
