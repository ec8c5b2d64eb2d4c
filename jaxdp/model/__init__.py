"""The forwarder crane, its grapple and the maneuvers (Section II of the seed paper).

`params`: the crane's constants (Fig. 1, Table I) and its assumed ranges and limits;
`state`: where each value sits in the state and input of eqs. 23-24; `kinematics`: the boom
tip and the grapple's point masses (eqs. 1-9); `dynamics`: the sway equations (eqs. 10-11) as
xdot = f(x, u); `maneuvers`: point-to-point tasks, the paper's A, B and C (Tables II-III);
`validity`: which maneuvers and cranes are physical.
"""

from . import state as state
from .dynamics import dynamics as dynamics
from .dynamics import sway_accelerations as sway_accelerations
from .kinematics import boom_tip_position as boom_tip_position
from .kinematics import boom_tip_velocity_acceleration as boom_tip_velocity_acceleration
from .kinematics import grapple_positions as grapple_positions
from .kinematics import tip_distance as tip_distance
from .maneuvers import MANEUVERS as MANEUVERS
from .maneuvers import Maneuver as Maneuver
from .maneuvers import goal_state as goal_state
from .maneuvers import initial_state as initial_state
from .maneuvers import maneuver as maneuver
from .maneuvers import validate_maneuver as validate_maneuver
from .params import HINGES as HINGES
from .params import CraneParams as CraneParams
from .validity import physically_valid as physically_valid
from .validity import validate_params as validate_params
