"""The MuJoCo simulator of the forwarder: the paper's Sections IV-B and IV-C, and beyond.

`model`: the MJCF model of the crane and grapple built from `CraneParams` (variants "paper"
and "physical", `forwarder.xml` beside it), its loader and the state conversions.
`prescribed`: the grapple's sway simulated by MuJoCo with the crane joints driven exactly
along a held-input plan (C MuJoCo and MJX): the cross-validation of eqs. 10-11.
`command`: a plan as the machine is commanded: its exact joint trajectory, 60 Hz samples,
hold or linear interpolation, the command CSV.
`servo`: PD position servos (gravity and velocity feed-forward) as MuJoCo actuators.
`feedforward`: the 60 Hz command of a plan: plain, servo-aware (through the servo and the
machine's inverse dynamics) or ILC; closes the execution gap.
`execute`: many servo executions at once (initial sway, commands, gains, payload, damping) in
C MuJoCo (`mujoco.rollout`, the CPU) or MJX (vmapped, a GPU).
`mjx_crane`: the servo model's state conversions, case parameters, gravity load and inverse
dynamics in MJX, shared by the MJX executions.
`evaluate`: a maneuver's plans executed and their residual sway measured (`jaxdp evaluate`).
`site_geometry`: the work site (`jaxdp.cycle.site`) as collision geoms of the servo model
and the crane's bodies as spheres; an execution's contacts and clearance (`simulate_on_site`).
`controlled`: controllers (`jaxdp.control`: open loop, feedback, replanning) run at 60 Hz on
the sway sensed in C MuJoCo or MJX, through the servos (`jaxdp evaluate --controller`).

Importing this package does not import mujoco (nor mujoco.mjx); the functions do.
"""

from .command import MODES as MODES
from .command import CommandedTrajectory as CommandedTrajectory
from .command import command_at as command_at
from .command import joint_trajectory as joint_trajectory
from .command import resample as resample
from .controlled import ControlCases as ControlCases
from .controlled import ControlledExecution as ControlledExecution
from .controlled import execute_controller as execute_controller
from .evaluate import SimulatedPlans as SimulatedPlans
from .evaluate import evaluate_plans as evaluate_plans
from .execute import SIMULATORS as SIMULATORS
from .execute import Execution as Execution
from .execute import ExecutionCases as ExecutionCases
from .execute import execute as execute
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
from .site_geometry import SiteExecution as SiteExecution
from .site_geometry import SiteReport as SiteReport
from .site_geometry import simulate_on_site as simulate_on_site
from .site_geometry import site_distances as site_distances
from .site_geometry import site_model as site_model
from .site_geometry import site_report as site_report
