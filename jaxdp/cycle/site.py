"""The forwarder's work site and its signed distances to the crane's swinging bodies.

Frame. Everything is in F_0, the crane's base frame of the seed paper (Fig. 1): the origin at
the crane's base (the foot of the column, d1 below the boom's pivot), z_0 up, x_0 along the
machine from the crane over the load space (th1 = 0; maneuver B starts "above the forwarder
basket" at th1 = 0), so the cab lies at -x_0 and the machine's rear at +x_0. Metres and
radians.

The site. The ground is the plane z = ``ground_z``. The load space (`LoadSpace`) is the bunk
floor, a box from x_min to x_max, +-half_width wide, its top at floor_z and floor_depth deep
(by default down to the ground, so it also stands for the frame, bogies and wheels under it),
with pairs of stakes, vertical capsules at y = +-half_width rising stake_height above the floor
at the positions stake_x along the machine. The headboard (between the crane and the load
space), the cab and the log piles lying on the ground are upright boxes (`Box`: centre, half
sizes along the box's own axes, yaw about z_0). `Site` holds them all as arrays, so it is a
pytree: a batch of sites (`stack_sites`) carries a leading axis on every leaf and is mapped
over with `jax.vmap`.

Distances. `box_distance`, `capsule_distance` and `half_space_distance` are the signed
distances of a point to one primitive (negative inside); `obstacle_distances` gives a point's
distance to every obstacle of a site (`obstacle_names`), `sphere_distances` a sphere's. The
crane's bodies are spheres (`BodyRadii`) at the boom tip (eqs. 1-3) and at the grapple's two
point masses m0 and m (eqs. 4-9): the grapple's upper link at m0, the grapple's claws with the
log bundle they hold at m ("the rest of the grapple, rotator, claws and any logs held", Table
I). `body_distances` gives each body's distance to each obstacle for a state x (eq. 23),
`clearance` the least of them and `soft_clearance` a smooth lower bound of it. All are
jax.numpy, unbatched, differentiable and traceable (jit, vmap over states and over sites).

Differentiability. The distances are smooth except where a distance function is not: a box's
outside distance is continuously differentiable, its inside distance has kinks on the box's
medial surfaces (points equally far from two faces) and at its edges; a capsule's distance is
not differentiable on its axis (the gradient there is taken as zero); the minimum in
`clearance` has a kink where two (body, obstacle) pairs tie, which `soft_clearance` smooths.

The file form (`site_to_dict`, `site_from_dict`, `site_to_json`, `site_from_json`,
`save_site`, `load_site`) is JSON with the fields of these NamedTuples, nested; reading it
checks every field (`validate_site`) and raises `SettingError` naming the field and what it
allows. `default_site` is a mid-size forwarder's site; ``default_site.json`` beside this module
holds the same numbers.
"""

from __future__ import annotations

import json
import os
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .. import io
from ..model import state
from ..model.kinematics import boom_tip_position, grapple_positions
from ..model.params import CraneParams
from ..validation import SettingError, shown

__all__ = [
    "Box",
    "Capsule",
    "LoadSpace",
    "Site",
    "BodyRadii",
    "BODY_NAMES",
    "SITE_VERSION",
    "default_site",
    "default_site_path",
    "stack_sites",
    "validate_site",
    "site_to_dict",
    "site_from_dict",
    "site_to_json",
    "site_from_json",
    "save_site",
    "load_site",
    "half_space_distance",
    "box_distance",
    "capsule_distance",
    "bunk_floor",
    "stakes",
    "site_boxes",
    "obstacle_names",
    "obstacle_distances",
    "sphere_distances",
    "body_positions",
    "body_distances",
    "clearance",
    "soft_clearance",
]

#: The version written in the file form, and the only one read.
SITE_VERSION = 1

#: The crane's bodies, in the order of `BodyRadii` and of the rows of `body_distances`.
BODY_NAMES = ("boom_tip", "grapple", "payload")


class Box(NamedTuple):
    """Upright boxes (rotated about z_0 only), one or a stack of n.

    Attributes:
      center: centres in F_0 [m], shape (3,) or (n, 3).
      half_size: half the box's length, width and height along its own axes [m], > 0, shape
        (3,) or (n, 3).
      yaw: rotation of the box about z_0 [rad], shape () or (n,).
    """

    center: Float[ArrayLike, "*n 3"]
    half_size: Float[ArrayLike, "*n 3"]
    yaw: Float[ArrayLike, "*n"]


class Capsule(NamedTuple):
    """Capsules: the points within `radius` of the segment from `a` to `b`, one or n.

    Attributes:
      a, b: the segment's ends in F_0 [m], shape (3,) or (n, 3).
      radius: [m], shape () or (n,).
    """

    a: Float[ArrayLike, "*n 3"]
    b: Float[ArrayLike, "*n 3"]
    radius: Float[ArrayLike, "*n"]


class LoadSpace(NamedTuple):
    """The load space: the bunk floor and its stakes (k pairs).

    Attributes:
      floor_z: height of the bunk floor's top in F_0 [m].
      floor_depth: depth of the floor's box below its top [m], > 0 (default: down to the
        ground).
      x_min, x_max: the floor's extent along x_0 [m], x_min < x_max.
      half_width: half the load space's width [m], > 0: the stakes stand at y = +-half_width.
      stake_height: the stakes' height above the floor [m], > stake_radius.
      stake_radius: the stakes' radius [m], > 0 and < half_width.
      stake_x: positions of the stake pairs along x_0 [m], within [x_min, x_max], shape (k,).
    """

    floor_z: Float[ArrayLike, ""]
    floor_depth: Float[ArrayLike, ""]
    x_min: Float[ArrayLike, ""]
    x_max: Float[ArrayLike, ""]
    half_width: Float[ArrayLike, ""]
    stake_height: Float[ArrayLike, ""]
    stake_radius: Float[ArrayLike, ""]
    stake_x: Float[ArrayLike, " k"]


class Site(NamedTuple):
    """A forwarder work site in F_0 (a pytree; a batch of sites has a leading axis on every
    leaf, `stack_sites`).

    Attributes:
      ground_z: height of the ground plane in F_0 [m] (the crane's base is -ground_z above
        the ground).
      load_space: the bunk floor and stakes (`LoadSpace`).
      headboard: the headboard between the crane and the load space, one `Box`.
      cab: the cab, one `Box`.
      piles: the log piles on the ground, a `Box` of p boxes (p >= 0).
    """

    ground_z: Float[ArrayLike, ""]
    load_space: LoadSpace
    headboard: Box
    cab: Box
    piles: Box


class BodyRadii(NamedTuple):
    """Radii of the spheres that stand for the crane's swinging bodies [m].

    CraneParams has no sizes; these are representative of a mid-size forwarder's grapple.

    Attributes:
      boom_tip: around the boom tip (eqs. 1-3): the telescope's end with the rotator's
        link, 0.2 m.
      grapple: around m0 (eqs. 4-9), the grapple's upper link and rotator, 0.3 m.
      payload: around m (eqs. 4-9), the grapple's claws and the log bundle they hold, 0.45 m
        (a bundle of about 0.3 m^2 cross-section is 0.31 m in radius; the claws reach
        further). The logs' length is not covered: a sphere is a bundle seen end-on.
    """

    boom_tip: float = 0.2
    grapple: float = 0.3
    payload: float = 0.45


# The default site: representative figures of a mid-size (12-14 t) forwarder with a crane of
# about 10 m reach, rounded, not taken from the drawing of any one machine.
_GROUND_Z = -1.7          # the crane's base (slewing ring on its pedestal) 1.7 m above ground
_FLOOR_Z = -0.3           # bunk floor 1.4 m above the ground
_X_MIN, _X_MAX = 1.0, 5.7  # 4.7 m long load space, just behind the headboard
_HALF_WIDTH = 1.35        # 2.7 m between the stakes
_STAKE_HEIGHT = 2.0       # stake tops 3.4 m above the ground: about 5.4 m^2 of load section
_STAKE_RADIUS = 0.1
_STAKE_X = (1.3, 2.75, 4.2, 5.6)  # four pairs of stakes, about 1.45 m apart


def default_site() -> Site:
    """A mid-size forwarder's work site (NumPy float64 arrays), the crane's base 1.7 m above
    the ground.

    Representative figures of a 12-14 t forwarder with a crane of about 10 m reach (the
    crane of `CraneParams` reaches 9.1 m from its column), rounded; not the drawing of any
    one machine:

    * ground 1.7 m below the crane's base (the slewing ring on its pedestal);
    * bunk floor 1.4 m above the ground, 4.7 m long (x_0 from 1.0 to 5.7 m), 2.7 m wide,
      its box reaching the ground (frame, bogies, wheels);
    * four pairs of stakes (x_0 = 1.3, 2.75, 4.2, 5.6 m), 2.0 m tall above the floor, radius
      0.1 m: a load section of about 5.4 m^2;
    * headboard 0.2 m thick at x_0 = 0.8-1.0 m, 2.9 m wide, 2.3 m above the floor;
    * cab 2 m long (x_0 = -3.0 to -1.0 m), 2 m wide, its roof 3.6 m above the ground, the box
      reaching the ground (front frame, wheels);
    * two log piles 4 m long (logs along the machine), 1.6 m wide, 0.8 m high, beside the
      machine: one on the +y_0 side centred at (4.2, 4.3) m, under the goal of the paper's
      maneuver B, one on the -y_0 side at (3.0, -4.3) m.

    Examples:
      >>> from jaxdp.cycle import default_site, obstacle_names
      >>> site = default_site()
      >>> float(site.ground_z), len(obstacle_names(site))
      (-1.7, 14)
    """
    f = lambda v: np.asarray(v, dtype=np.float64)
    ground = _GROUND_Z
    load_space = LoadSpace(
        floor_z=f(_FLOOR_Z), floor_depth=f(round(_FLOOR_Z - ground, 12)), x_min=f(_X_MIN),
        x_max=f(_X_MAX), half_width=f(_HALF_WIDTH), stake_height=f(_STAKE_HEIGHT),
        stake_radius=f(_STAKE_RADIUS), stake_x=f(_STAKE_X))
    # headboard: x_0 0.8 .. 1.0, y_0 +-1.45, z_0 from the floor (-0.3) to 2.0
    headboard = Box(center=f([0.9, 0.0, 0.85]), half_size=f([0.1, 1.45, 1.15]), yaw=f(0.0))
    # cab: x_0 -3.0 .. -1.0, y_0 +-1.0, z_0 from the ground (-1.7) to its roof (1.9)
    cab = Box(center=f([-2.0, 0.0, 0.1]), half_size=f([1.0, 1.0, 1.8]), yaw=f(0.0))
    # piles: on the ground (z_0 -1.7 .. -0.9)
    piles = Box(center=f([[4.2, 4.3, -1.3], [3.0, -4.3, -1.3]]),
                half_size=f([[2.0, 0.8, 0.4], [2.0, 0.8, 0.4]]), yaw=f([0.0, 0.0]))
    return Site(f(ground), load_space, headboard, cab, piles)


def default_site_path() -> str:
    """Path of ``default_site.json``, `default_site` in the file form, beside this module."""
    return os.path.join(os.path.dirname(os.path.abspath(__file__)), "default_site.json")


def stack_sites(sites) -> Site:
    """Sites with the same numbers of stakes and piles stacked into a batch (NumPy arrays, a
    leading axis on every leaf), for `jax.vmap`."""
    sites = list(sites)
    if not sites:
        raise SettingError("sites", "sites must hold at least one site")
    for i, s in enumerate(sites):
        validate_site(s)
        for name, a, b in (("load_space.stake_x", s.load_space.stake_x,
                            sites[0].load_space.stake_x),
                           ("piles.center", s.piles.center, sites[0].piles.center)):
            if np.shape(a) != np.shape(b):
                raise SettingError(name, f"{name} of site {i} has shape {np.shape(a)}, site 0's "
                                   f"{np.shape(b)}: stacked sites need the same numbers of "
                                   "stakes and piles")
    return jax.tree.map(lambda *leaves: np.stack([np.asarray(v) for v in leaves]), *sites)


# --- the file form -----------------------------------------------------------------------

# Each field: its shape ("k" stakes, "p" piles) and its rule ("any": finite, "positive":
# finite and > 0), with the unit that messages give.
_FIELDS = {
    "ground_z": ((), "any"),
    "load_space": {
        "floor_z": ((), "any"),
        "floor_depth": ((), "positive"),
        "x_min": ((), "any"),
        "x_max": ((), "any"),
        "half_width": ((), "positive"),
        "stake_height": ((), "positive"),
        "stake_radius": ((), "positive"),
        "stake_x": (("k",), "any"),
    },
    "headboard": {"center": ((3,), "any"), "half_size": ((3,), "positive"), "yaw": ((), "any")},
    "cab": {"center": ((3,), "any"), "half_size": ((3,), "positive"), "yaw": ((), "any")},
    "piles": {"center": (("p", 3), "any"), "half_size": (("p", 3), "positive"),
              "yaw": (("p",), "any")},
}
_TYPES = {"load_space": LoadSpace, "headboard": Box, "cab": Box, "piles": Box}
_SIZES = {"k": "load_space.stake_x", "p": "piles.center"}
_UNIT = {"yaw": "rad"}


def _leaves(fields=_FIELDS, prefix=""):
    """(dotted name, shape, rule) of every field, in the order of the NamedTuples."""
    for key, spec in fields.items():
        if isinstance(spec, dict):
            yield from _leaves(spec, prefix + key + ".")
        else:
            yield prefix + key, spec[0], spec[1]


def _get(site: Site, name: str):
    value = site
    for part in name.split("."):
        value = getattr(value, part)
    return value


def _shape_text(shape) -> str:
    return "(" + ", ".join(str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"


def validate_site(site: Site) -> Site:
    """`site` if it is a valid site (or a batch of sites), else `SettingError` naming the field.

    Checks every field's shape (a batch: the same leading axes as ``ground_z`` on every leaf;
    stake_x (k,); piles' center and half_size (p, 3) and yaw (p,) with one p), that every value
    is finite, that sizes (half sizes, floor_depth, half_width, stake_height, stake_radius) are
    > 0, and that x_min < x_max, stake_radius < stake_height, stake_radius < half_width and
    every stake_x lies within [x_min, x_max]. For a batch the message names the first bad
    site.
    """
    if not isinstance(site, Site):
        raise SettingError("site", f"site must be a Site, got {type(site).__name__}")
    values = {}
    for name, _, _ in _leaves():
        try:
            values[name] = np.asarray(_get(site, name), dtype=np.float64)
        except (TypeError, ValueError):
            raise SettingError(name, f"{name} must be numbers, got {shown(_get(site, name))}"
                               ) from None
    lead = values["ground_z"].shape
    sizes = {}
    for name, shape, _ in _leaves():
        v = values[name]
        for i, s in enumerate(shape):
            if isinstance(s, str) and s not in sizes and v.ndim == len(lead) + len(shape):
                sizes[s] = v.shape[len(lead) + i]
        want = lead + tuple(sizes.get(s, s) for s in shape)
        if v.shape != want:
            note = ""
            for s in shape:
                if isinstance(s, str) and s in sizes:
                    note = " (one per stake pair" if s == "k" else " (one per pile"
                    if _SIZES[s] != name:
                        note += f", as {_SIZES[s]} has {sizes[s]}"
                    note += ")"
            batch = f" for a batch of sites {_shape_text(lead)}" if lead else ""
            raise SettingError(name, f"{name} must have shape {_shape_text(want)}{note}{batch}, "
                               f"got {_shape_text(v.shape)}")
    for name, shape, rule in _leaves():
        v = values[name]
        if not np.all(np.isfinite(v)):
            raise SettingError(name, f"{name} must be finite, got {_first(v, ~np.isfinite(v))}"
                               f"{_where(v, ~np.isfinite(v), lead)}")
        if rule == "positive" and not np.all(v > 0):
            raise SettingError(name, f"{name} must be > 0 m, got {_first(v, ~(v > 0))}"
                               f"{_where(v, ~(v > 0), lead)}")
    ls = {k: values["load_space." + k] for k in LoadSpace._fields}

    def rule(name, ok, text, v):
        ok = np.asarray(ok)
        if not np.all(ok):
            raise SettingError(name, f"{name} {text}, got {_first(v, ~ok)}{_where(v, ~ok, lead)}")

    rule("load_space.x_max", ls["x_max"] > ls["x_min"], "must be > load_space.x_min",
         ls["x_max"])
    rule("load_space.stake_radius", ls["stake_radius"] < ls["stake_height"],
         "must be < load_space.stake_height", ls["stake_radius"])
    rule("load_space.stake_radius", ls["stake_radius"] < ls["half_width"],
         "must be < load_space.half_width", ls["stake_radius"])
    x = ls["stake_x"]
    lo, hi = ls["x_min"][..., None], ls["x_max"][..., None]
    rule("load_space.stake_x", (x >= lo) & (x <= hi),
         "must lie within [load_space.x_min, load_space.x_max]", x)
    return site


def _first(v, bad) -> str:
    """The first bad value of `v`, as a message shows it."""
    return shown(float(v[bad].reshape(-1)[0]) if v.ndim else float(v))


def _where(v, bad, lead) -> str:
    """Where the first bad value of `v` is: " (site i)" in a batch, " (pile j)" or " (stake
    pair j)" for a stack; empty for a single value."""
    if not v.ndim:
        return ""
    index = tuple(int(i[0]) for i in np.nonzero(bad))
    parts = []
    if lead:
        parts.append(f"site {int(np.ravel_multi_index(index[:len(lead)], lead))}")
        index = index[len(lead):]
    if index:
        parts.append(f"entry {list(index)}")
    return f" ({', '.join(parts)})" if parts else ""


def site_to_dict(site: Site) -> dict:
    """`site` as nested dicts and lists of floats (``version`` first), what `site_to_json`
    writes. A batch of sites gives lists one level deeper."""
    out = {"version": SITE_VERSION}
    for key, spec in _FIELDS.items():
        value = getattr(site, key)
        if isinstance(spec, dict):
            out[key] = {k: np.asarray(getattr(value, k), dtype=np.float64).tolist() for k in spec}
        else:
            out[key] = np.asarray(value, dtype=np.float64).tolist()
    return out


def _numbers(name, value):
    """`value` (nested lists of numbers) as a float64 array, else `SettingError`."""

    def bad(v):
        if isinstance(v, list):
            return any(bad(e) for e in v)
        return isinstance(v, bool) or not isinstance(v, (int, float))

    if bad(value):
        raise SettingError(name, f"{name} must be a number or a list of numbers, got "
                           f"{shown(value)}")
    try:
        return np.asarray(value, dtype=np.float64)
    except ValueError:  # ragged lists
        raise SettingError(name, f"{name} must be a number or a rectangular list of numbers, "
                           f"got {shown(value)}") from None


def site_from_dict(d) -> Site:
    """The `Site` (NumPy float64 arrays) that `site_to_dict` gave; checked by `validate_site`.

    Raises:
      SettingError: a field missing, not known, not numbers, of the wrong shape, not finite or
        out of its range (the message names the field, such as ``piles.half_size``, and what it
        allows). An empty list of piles (``[]``) is read as shape (0, 3) or (0,).
    """
    if not isinstance(d, dict):
        raise SettingError("site", f"site must be a JSON object, got {type(d).__name__}")
    version = d.get("version", SITE_VERSION)
    if version != SITE_VERSION:
        raise SettingError("version", f"version must be {SITE_VERSION}, got {shown(version)}")

    def group(fields, obj, prefix):
        if not isinstance(obj, dict):
            raise SettingError(prefix.rstrip("."), f"{prefix.rstrip('.')} must be a JSON "
                               f"object with the fields {list(fields)}, got {shown(obj)}")
        unknown = [k for k in obj if k not in fields and not (prefix == "" and k == "version")]
        if unknown:
            name = prefix + str(unknown[0])
            raise SettingError(name, f"{name} is not a field of the site; the fields here are "
                               f"{list(fields)}")
        out = {}
        for key, spec in fields.items():
            name = prefix + key
            if key not in obj:
                raise SettingError(name, f"{name} is missing: the site needs it"
                                   + (f" ({_describe(spec)})" if not isinstance(spec, dict)
                                      else ""))
            if isinstance(spec, dict):
                out[key] = _TYPES[key](**group(spec, obj[key], name + "."))
            else:
                v = _numbers(name, obj[key])
                if v.size == 0 and len(spec[0]) > 1:
                    v = v.reshape((0,) + tuple(spec[0][1:]))
                out[key] = v
        return out

    return validate_site(Site(**group(_FIELDS, d, "")))


def _describe(spec) -> str:
    shape, rule = spec
    shape = "a number" if not shape else f"shape {_shape_text(shape)}"
    return shape + (", every value > 0 m" if rule == "positive" else "")


def site_to_json(site: Site) -> str:
    """`site` as JSON text (`site_to_dict`, indented, a newline at the end). Floats are written
    exactly (Python's shortest round-trip form), so `site_from_json` gives the same numbers.

    Examples:
      >>> from jaxdp.cycle import default_site, site_from_json, site_to_json
      >>> text = site_to_json(default_site())
      >>> site_to_json(site_from_json(text)) == text
      True
    """
    return _dumps(site_to_dict(site)) + "\n"


def _dumps(obj, indent: str = "") -> str:
    """JSON of nested dicts and lists: dicts one key a line, a list of numbers on one line, a
    list of lists one inner list a line."""
    inner = indent + "  "
    if isinstance(obj, dict):
        items = (f"{inner}{json.dumps(k)}: {_dumps(v, inner)}" for k, v in obj.items())
        return "{\n" + ",\n".join(items) + "\n" + indent + "}"
    if isinstance(obj, list) and any(isinstance(v, list) for v in obj):
        return "[\n" + ",\n".join(inner + _dumps(v, inner) for v in obj) + "\n" + indent + "]"
    return json.dumps(obj, allow_nan=False, separators=(", ", ": "))


def site_from_json(text: str) -> Site:
    """The `Site` in JSON `text` (`site_from_dict`); text that is not JSON is a `SettingError`
    named ``site``."""
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise SettingError("site", f"site is not valid JSON: {e}") from None
    return site_from_dict(d)


def save_site(path, site: Site) -> str:
    """Write `site` as JSON to `path` atomically (`jaxdp.io.write_text_atomic`); returns the
    path. The site is checked first (`validate_site`)."""
    validate_site(site)
    return io.write_text_atomic(path, site_to_json(site))


def load_site(path) -> Site:
    """The `Site` in the JSON file `path`.

    Raises:
      OSError: the file cannot be read.
      SettingError: the file is not JSON or a field is wrong; the message names the field and
        ends with the file's name.
    """
    path = os.fspath(path)
    with open(path, encoding="utf-8") as f:
        text = f.read()
    try:
        return site_from_json(text)
    except SettingError as e:
        raise SettingError(e.name, f"{e.message} (in {path})") from None


# --- signed distances ----------------------------------------------------------------------


def _norm(v: Float[Array, "*b 3"]) -> Float[Array, "*b"]:
    """|v| with a zero gradient at v = 0 (where jnp.linalg.norm's is NaN)."""
    s = jnp.sum(v * v, axis=-1)
    positive = s > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, s, 1.0)), 0.0)


def half_space_distance(
    p: Float[ArrayLike, " 3"], normal: Float[ArrayLike, " 3"], offset: Float[ArrayLike, ""]
) -> Float[Array, ""]:
    """Signed distance of point p to the half space {y: n . y <= offset}, n = normal / |normal|
    (negative inside): n . p - offset. Smooth everywhere.

    Examples:
      >>> import numpy as np
      >>> from jaxdp.cycle import half_space_distance
      >>> up = np.array([0.0, 0.0, 1.0])
      >>> round(float(half_space_distance(np.array([1.0, 2.0, 0.5]), up, -1.7)), 12)  # ground
      2.2
    """
    p, normal = jnp.asarray(p), jnp.asarray(normal, dtype=jnp.result_type(p, float))
    n = normal / _norm(normal)
    return jnp.dot(n, p) - offset


def box_distance(p: Float[ArrayLike, " 3"], box: Box) -> Float[Array, ""]:
    """Signed distance of point p to one upright box (negative inside).

    In the box's frame (p - center turned by -yaw about z_0), with q = |p_local| - half_size,
    the distance is |max(q, 0)| + min(max_i q_i, 0): the Euclidean distance outside, minus the
    distance to the nearest face inside. Outside it is continuously differentiable; inside it
    has kinks on the medial surfaces (equally far from two faces), and across the surface at
    the edges and corners.

    Args:
      p: the point in F_0 [m], shape (3,).
      box: one `Box` (center (3,), half_size (3,), yaw ()).

    Examples:
      >>> import numpy as np
      >>> from jaxdp.cycle import Box, box_distance
      >>> unit = Box(np.zeros(3), np.ones(3), np.array(0.0))  # the cube [-1, 1]^3
      >>> float(box_distance(np.array([4.0, 5.0, 0.5]), unit))  # 3-4-5 from its edge
      5.0
      >>> float(box_distance(np.array([0.5, 0.0, 0.0]), unit))  # inside
      -0.5
    """
    p = jnp.asarray(p)
    center, half_size = jnp.asarray(box.center), jnp.asarray(box.half_size)
    c, s = jnp.cos(box.yaw), jnp.sin(box.yaw)
    d = p - center
    local = jnp.stack([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])
    q = jnp.abs(local) - half_size
    return _norm(jnp.maximum(q, 0.0)) + jnp.minimum(jnp.max(q), 0.0)


def capsule_distance(p: Float[ArrayLike, " 3"], capsule: Capsule) -> Float[Array, ""]:
    """Signed distance of point p to one capsule (negative inside): the distance to the segment
    a-b less the radius. Not differentiable on the segment itself (the gradient there is zero)
    nor, inside, where the nearest point of the segment switches between an end and the rest.

    Args:
      p: the point in F_0 [m], shape (3,).
      capsule: one `Capsule` (a, b (3,), radius ()).

    Examples:
      >>> import numpy as np
      >>> from jaxdp.cycle import Capsule, capsule_distance
      >>> stake = Capsule(np.zeros(3), np.array([0.0, 0.0, 2.0]), np.array(0.1))
      >>> round(float(capsule_distance(np.array([1.0, 0.0, 1.0]), stake)), 12)  # beside it
      0.9
      >>> round(float(capsule_distance(np.array([0.0, 0.0, 3.0]), stake)), 12)  # above it
      0.9
    """
    p = jnp.asarray(p)
    a, b = jnp.asarray(capsule.a), jnp.asarray(capsule.b)
    ab = b - a
    length2 = jnp.dot(ab, ab)
    t = jnp.clip(jnp.dot(p - a, ab) / jnp.where(length2 > 0, length2, 1.0), 0.0, 1.0)
    return _norm(p - a - t * ab) - capsule.radius


def bunk_floor(load_space: LoadSpace) -> Box:
    """The bunk floor as a `Box`: x_0 from x_min to x_max, y_0 within +-half_width, z_0 from
    floor_z - floor_depth to floor_z."""
    ls = load_space
    zero = jnp.zeros_like(jnp.asarray(ls.floor_z))
    center = jnp.stack([(ls.x_min + ls.x_max) / 2, zero, ls.floor_z - ls.floor_depth / 2])
    half_size = jnp.stack([(ls.x_max - ls.x_min) / 2, ls.half_width + zero,
                           ls.floor_depth / 2 + zero])
    return Box(center, half_size, zero)


def stakes(load_space: LoadSpace) -> Capsule:
    """The stakes as a `Capsule` of 2k: the +y_0 row (one per stake_x), then the -y_0 row.
    Each rises from the floor; its rounded top is stake_height above the floor."""
    ls = load_space
    x = jnp.concatenate([jnp.asarray(ls.stake_x), jnp.asarray(ls.stake_x)])
    k = jnp.shape(ls.stake_x)[0]
    one = jnp.ones_like(x)
    y = jnp.concatenate([jnp.ones(k), -jnp.ones(k)]).astype(x.dtype) * ls.half_width
    a = jnp.stack([x, y, ls.floor_z * one], axis=-1)
    b = jnp.stack([x, y, (ls.floor_z + ls.stake_height - ls.stake_radius) * one], axis=-1)
    return Capsule(a, b, ls.stake_radius * one)


def site_boxes(site: Site) -> Box:
    """Every box of the site as one `Box` of 3 + p: the bunk floor, the headboard, the cab,
    then the piles."""
    floor = bunk_floor(site.load_space)
    single = (floor, site.headboard, site.cab)
    return Box(*(jnp.concatenate([jnp.stack([jnp.asarray(getattr(b, f)) for b in single]),
                                  jnp.asarray(getattr(site.piles, f))])
                 for f in Box._fields))


def obstacle_names(site: Site) -> tuple[str, ...]:
    """The obstacles in the order of `obstacle_distances`: ``ground``, ``bunk_floor``,
    ``headboard``, ``cab``, ``pile_0`` ... ``pile_{p-1}``, ``stake_+y_0`` ...
    ``stake_+y_{k-1}``, ``stake_-y_0`` ... (1 + 3 + p + 2k names, of one site)."""
    k, p = np.shape(site.load_space.stake_x)[-1], np.shape(site.piles.center)[-2]
    return (("ground", "bunk_floor", "headboard", "cab")
            + tuple(f"pile_{i}" for i in range(p))
            + tuple(f"stake_{side}_{i}" for side in ("+y", "-y") for i in range(k)))


def obstacle_distances(site: Site, point: Float[ArrayLike, " 3"]) -> Float[Array, " n"]:
    """Signed distance of a point to each obstacle of one site [m] (negative inside), in the
    order of `obstacle_names`, shape (1 + 3 + p + 2k,).

    Examples:
      >>> import numpy as np
      >>> from jaxdp.cycle import default_site, obstacle_distances, obstacle_names
      >>> site = default_site()
      >>> d = obstacle_distances(site, np.array([3.0, 0.0, 1.0]))  # over the load space
      >>> {n: round(float(v), 3) for n, v in zip(obstacle_names(site), d)
      ...  if n in ("ground", "bunk_floor")}
      {'ground': 2.7, 'bunk_floor': 1.3}
    """
    point = jnp.asarray(point)
    up = jnp.array([0.0, 0.0, 1.0], dtype=point.dtype)
    ground = half_space_distance(point, up, site.ground_z)
    boxes = jax.vmap(box_distance, in_axes=(None, 0))(point, site_boxes(site))
    capsules = jax.vmap(capsule_distance, in_axes=(None, 0))(point, stakes(site.load_space))
    return jnp.concatenate([ground[None], boxes, capsules.astype(boxes.dtype)])


def sphere_distances(
    site: Site, center: Float[ArrayLike, " 3"], radius: Float[ArrayLike, ""]
) -> Float[Array, " n"]:
    """Signed distance of a sphere to each obstacle of one site [m] (negative: overlapping), in
    the order of `obstacle_names`: `obstacle_distances` of its centre less its radius."""
    return obstacle_distances(site, center) - radius


def body_positions(x: Float[ArrayLike, " 12"], params: CraneParams) -> Float[Array, "3 3"]:
    """Centres of the crane's bodies for state x (eq. 23) in F_0 [m], one row each in the order
    of `BODY_NAMES`: the boom tip (eqs. 1-3), m0 and m (eqs. 7-9), shape (3, 3)."""
    x = jnp.asarray(x)
    q = x[state.JOINTS]
    th5, th6 = x[state.SWAY_ANGLES[0]], x[state.SWAY_ANGLES[1]]
    m0, m = grapple_positions(q, th5, th6, params)
    return jnp.stack([boom_tip_position(q, params), m0, m])


def body_distances(
    x: Float[ArrayLike, " 12"], site: Site, params: CraneParams = CraneParams(),
    radii: BodyRadii = BodyRadii(),
) -> Float[Array, "3 n"]:
    """Signed distance of each crane body (sphere) to each obstacle of one site [m], shape
    (3, n): rows in the order of `BODY_NAMES` (boom tip, grapple at m0, payload at m),
    columns in that of `obstacle_names`. Negative where a body overlaps an obstacle.

    Args:
      x: the state (eq. 23), shape (12,); only the joints and the sway angles are used.
      site: one `Site` (vmap for a batch of sites).
      params: the crane (the DH constants and l0, l1, l2).
      radii: the bodies' radii (`BodyRadii`).
    """
    centers = body_positions(x, params)
    r = jnp.stack([jnp.asarray(v, dtype=centers.dtype) for v in radii])
    return jax.vmap(sphere_distances, in_axes=(None, 0, 0))(site, centers, r)


def clearance(
    x: Float[ArrayLike, " 12"], site: Site, params: CraneParams = CraneParams(),
    radii: BodyRadii = BodyRadii(),
) -> Float[Array, ""]:
    """The minimum clearance of state x [m]: the least of `body_distances` (negative: a body
    overlaps an obstacle). Its gradient is that of the nearest (body, obstacle) pair, with a
    kink where two pairs tie (`soft_clearance` is smooth).

    Examples:
      >>> import jaxdp
      >>> from jaxdp.cycle import clearance, default_site
      >>> from jaxdp.model.maneuvers import goal_state
      >>> x = goal_state(jaxdp.maneuver("B"))  # above the +y_0 pile
      >>> round(float(clearance(x, default_site())), 3)
      0.254
    """
    return jnp.min(body_distances(x, site, params, radii))


def soft_clearance(
    x: Float[ArrayLike, " 12"], site: Site, params: CraneParams = CraneParams(),
    radii: BodyRadii = BodyRadii(), smoothing: Float[ArrayLike, ""] = 0.05,
) -> Float[Array, ""]:
    """A smooth lower bound of `clearance` [m]: -s log sum exp(-d / s) over `body_distances` d
    with the smoothing length s [m] (> 0), within s log(3 n) below the minimum, and equal to it
    as s -> 0. Smooth in x wherever the distances are."""
    d = body_distances(x, site, params, radii).reshape(-1)
    return -smoothing * jax.nn.logsumexp(-d / smoothing)
