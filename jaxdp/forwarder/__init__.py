"""High-fidelity evaluation of crane plans in MuJoCo (issue 3).

`model`: the MJCF model of the crane and grapple built from `CraneParams`
(variants "paper" and "physical"), its loader and the state conversions.
`servo`: plans commanded at 60 Hz to PD position servos (gravity and velocity
feed-forward) on the physical variant, CPU MuJoCo.
`prescribed`: the grapple's sway simulated by MuJoCo with the crane joints
driven exactly along a held-input plan (`simulate_prescribed` on CPU MuJoCo,
`simulate_prescribed_mjx` in MJX).

Importing this package does not import mujoco (nor mujoco.mjx); the functions do.
"""

from .model import ACTUATED_JOINTS as ACTUATED_JOINTS
from .model import VARIANTS as VARIANTS
from .model import build_mjcf as build_mjcf
from .model import joint_addresses as joint_addresses
from .model import load_model as load_model
from .model import qpos_qvel_to_state as qpos_qvel_to_state
from .model import state_to_qpos_qvel as state_to_qpos_qvel
from .prescribed import Prescribed as Prescribed
from .prescribed import simulate_prescribed as simulate_prescribed
from .prescribed import simulate_prescribed_mjx as simulate_prescribed_mjx
from .servo import ServoGains as ServoGains
from .servo import ServoRollout as ServoRollout
from .servo import servo_model as servo_model
from .servo import simulate_servo as simulate_servo
