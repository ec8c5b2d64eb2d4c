"""The work cycle: the forwarder's work site and the crane's clearance from it.

`site`: the site as a value type (`Site`: the ground, the load space with its bunk floor and
stakes, the headboard, the cab and the log piles, in the crane's base frame F_0), its JSON
form, and signed distances from it to the crane's swinging bodies (the boom tip and the
grapple's point masses of eqs. 4-9), differentiable and mappable over states and sites.

`path`: a global path in joint space from a pick pose to a drop pose that keeps the hanging
grapple's envelope clear of the site by a margin (`plan_path`: RRT-Connect or a lazy A* on a
joint-space lattice, shortcut smoothing), and its rest-to-rest timing within the crane's
limits with held accelerations for a planner's nominal (`time_parameterize`).

`move`: one move of the work cycle from a pick point to a drop point (`plan_cycle`): the
poses that hang the payload there, the global path, its timing, and the anti-sway plan along
it under the crane's limits and the site's clearance (`jaxdp.plan_constrained`), judged for
collisions and residual sway (`CycleMove`).

`shortest`: the shortest ok move (`shortest_cycle`): from the path's timing, bisected on the
move's verdict down toward the straight move's bang-bang bound.

`batch`: many moves: seeded random picks on the log piles and drops in the load space
(`random_cycles`), planned as a batch with one compiled plan for all (`plan_cycles`), failures
recorded by reason, and their summary (`summarize_cycles`).
"""

from .batch import FAILURE_REASONS as FAILURE_REASONS
from .batch import CycleBatch as CycleBatch
from .batch import CycleCases as CycleCases
from .batch import CycleSimulation as CycleSimulation
from .batch import plan_cycles as plan_cycles
from .batch import random_cycles as random_cycles
from .batch import summarize_cycles as summarize_cycles
from .move import RANGE_PAYLOADS as RANGE_PAYLOADS
from .move import CycleMove as CycleMove
from .move import Nearest as Nearest
from .move import plan_cycle as plan_cycle
from .path import DEFAULT_MARGIN as DEFAULT_MARGIN
from .path import PATH_METHODS as PATH_METHODS
from .path import Lattice as Lattice
from .path import NoPathError as NoPathError
from .path import Path as Path
from .path import PathConfig as PathConfig
from .path import PathTrajectory as PathTrajectory
from .path import build_lattice as build_lattice
from .path import check_pose as check_pose
from .path import edge_clearances as edge_clearances
from .path import find_path as find_path
from .path import hanging_pose as hanging_pose
from .path import hanging_poses as hanging_poses
from .path import hanging_state as hanging_state
from .path import motion_bound as motion_bound
from .path import path_length as path_length
from .path import plan_path as plan_path
from .path import pose_clearance as pose_clearance
from .path import pose_clearances as pose_clearances
from .path import shortcut as shortcut
from .path import time_parameterize as time_parameterize
from .shortest import ShortestCycle as ShortestCycle
from .shortest import shortest_cycle as shortest_cycle
from .site import BODY_NAMES as BODY_NAMES
from .site import BodyRadii as BodyRadii
from .site import Box as Box
from .site import Capsule as Capsule
from .site import LoadSpace as LoadSpace
from .site import Site as Site
from .site import body_distances as body_distances
from .site import body_positions as body_positions
from .site import box_distance as box_distance
from .site import capsule_distance as capsule_distance
from .site import clearance as clearance
from .site import default_site as default_site
from .site import default_site_path as default_site_path
from .site import half_space_distance as half_space_distance
from .site import load_site as load_site
from .site import obstacle_distances as obstacle_distances
from .site import obstacle_names as obstacle_names
from .site import save_site as save_site
from .site import site_from_dict as site_from_dict
from .site import site_from_json as site_from_json
from .site import site_to_dict as site_to_dict
from .site import site_to_json as site_to_json
from .site import soft_clearance as soft_clearance
from .site import sphere_distances as sphere_distances
from .site import stack_sites as stack_sites
from .site import validate_site as validate_site
