"""High-fidelity evaluation of crane plans in MuJoCo (issue 3).

`model`: the MJCF model of the crane and grapple built from `CraneParams`
(variants "paper" and "physical"), its loader and the state conversions.
`servo`: PD position servos (gravity and velocity feed-forward) as actuators of the
physical variant; plans commanded at 60 Hz, stepped by C MuJoCo.
`feedforward`: the 60 Hz command of a plan: plain, servo-aware (through the servo and the
machine's inverse dynamics) or ILC; closes the execution gap.
`batch`: `execute` many cases (initial sway, commands, gains, payload, damping) in C MuJoCo
or MJX (vmap); `evaluate.simulate_plans`: one maneuver's plans in the simulator.
`prescribed`: the grapple's sway simulated by MuJoCo with the crane joints
driven exactly along a held-input plan (`simulate_prescribed` on CPU MuJoCo,
`simulate_prescribed_mjx` in MJX).

Importing this package does not import mujoco (nor mujoco.mjx); the functions do.
"""

from .batch import SIMULATORS as SIMULATORS
from .batch import Execution as Execution
from .batch import ExecutionCases as ExecutionCases
from .batch import execute as execute
from .evaluate import SimulatedPlans as SimulatedPlans
from .evaluate import simulate_plans as simulate_plans
from .feedforward import COMMANDS as COMMANDS
from .feedforward import ilc_samples as ilc_samples
from .feedforward import servo_aware_samples as servo_aware_samples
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
from .servo import servo_gains as servo_gains
from .servo import servo_model as servo_model
from .servo import simulate_servo as simulate_servo
