"""The work cycle: the forwarder's work site and the crane's clearance from it.

`site`: the site as a value type (`Site`: the ground, the load space with its bunk floor and
stakes, the headboard, the cab and the log piles, in the crane's base frame F_0), its JSON
form, and signed distances from it to the crane's swinging bodies (the boom tip and the
grapple's point masses of eqs. 4-9), differentiable and mappable over states and sites.
"""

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
