"""The shortest move of the work cycle: the least tf at which `plan_cycle` is ok.

A move's duration is bounded below by the straight joint-space move's bang-bang time at the
limits (`jaxdp.search.time_bounds`: no rest-to-rest motion within the rate and acceleration
limits is shorter, whatever its path), and the global path's own timing
(`jaxdp.cycle.path.time_parameterize`, stopping at every via-point) is a first guess that the
constrained plan, free to round the path's corners within the site's clearance, may beat.
`shortest_cycle` plans the move at the path's timing, lengthens it by `growth` until the move
is ok (collision-free with the clearance between the steps too, feasible, within the limits,
at the goal, the residual sway within the verdict's bound), then bisects geometrically
between the longest tf found not ok and the shortest found ok until they are within
`rel_tol` of each other. Every plan is a whole `plan_cycle`: the same seed gives the same
path, and one judgement is compiled for the longest tf tried (the check's substeps).

The search assumes the verdict monotone in tf: a move that is ok stays ok when it is given
longer, which the limits make likely (a longer move needs less of them) but the site's
clearance and the augmented Lagrangian's convergence do not guarantee. Whether it holds or
not, the result is read off the verdicts judged: the move returned is the one planned at the
shortest tf judged ok (never a tf not judged), and the bracket's lower end is the longest tf
judged not ok below it. With a monotone verdict the least ok tf lies between them; without,
they are a local edge of the verdict only: an ok tf below a band of tfs not ok that the
bisection landed in, or below the path's timing where that is not ok, is not searched for (a
tf not ok above the result is never tried and changes nothing). A coarse scan of the bracket
before bisecting would find such a band only where it is wider than the scan's spacing, and
costs plans (each a whole `plan_cycle`: three points narrow the bracket fourfold, as two
bisections do, a plan more of the six or so a search makes), so none is made; every tf tried
and its verdict come with the result, to check the assumption against. The gradient-based
minimum-tf search of `jaxdp.search.search_tf` differentiates the unconstrained plan in tf;
the constrained plan under the site is searched here by its verdict alone.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import NamedTuple

import jax.numpy as jnp
from jaxtyping import ArrayLike

from .. import validation
from ..metrics import Check
from ..model.maneuvers import Maneuver
from ..model.params import CraneParams
from ..search.tf import time_bounds
from .move import CycleMove, plan_cycle
from .site import Site

__all__ = ["ShortestCycle", "shortest_cycle"]


class ShortestCycle(NamedTuple):
    """The result of `shortest_cycle`.

    Attributes:
      move: the move planned at `tf_min`, judged ok (`CycleMove`), or, where none was ok, the
        last move tried.
      found: a move was ok.
      tf_min: the shortest tf judged ok of every tf tried [s] (NaN where none). With a
        monotone verdict the least ok tf lies in (tf_below, tf_min], and tf_min <= tf_below
        (1 + `rel_tol`) unless `max_plans` ran out; without, tf_min is judged ok all the same
        but a shorter ok tf may exist (the module's text).
      tf_below: the longest tf judged not ok below tf_min [s] (the bang-bang bound where every
        tf tried below it was ok; where none was ok, the longest tf tried).
      bang_bang: the lower bound, the straight move's bang-bang time at the limits [s].
      path_tf: the global path's own timing within the limits [s].
      tried_tf: every tf planned, in order [s]; tried_ok: its verdict; tried_reasons: why not
        ok.
      seconds: the wall time [s].
    """

    move: CycleMove
    found: bool
    tf_min: float
    tf_below: float
    bang_bang: float
    path_tf: float
    tried_tf: tuple
    tried_ok: tuple
    tried_reasons: tuple
    seconds: float


def shortest_cycle(
    site: Site,
    pick: ArrayLike | Sequence[float],
    drop: ArrayLike | Sequence[float],
    params: CraneParams = CraneParams(),
    *,
    rel_tol: float = 0.02,
    growth: float = 1.25,
    max_tf: float | None = None,
    max_plans: int = 12,
    progress: Callable[[str], None] | None = None,
    **move_options,
) -> ShortestCycle:
    """The shortest ok move from `pick` to `drop` (the module's text).

    Args:
      site, pick, drop, params: as `plan_cycle`.
      rel_tol: stop when the shortest tf found ok is within this fraction of the longest
        found not ok, in (0, 1).
      growth: the factor by which tf grows from the path's timing until a move is ok, > 1.
      max_tf: the longest tf tried [s] (default 3 times the path's timing).
      max_plans: the most moves planned, >= 1.
      progress: called with a line of text per plan (None: silent).
      **move_options: `plan_cycle`'s keyword settings (payload_range, clearance, steps,
        path_config, al, bounds, ...), but not `tf` or `check`.

    Returns:
      `ShortestCycle`. It assumes the verdict monotone in tf (the module's text); where it is
      not, `move` is still the ok move at the shortest tf judged ok (`tf_min`), with the
      longest tf judged not ok below it (`tf_below`), but a shorter ok move may exist.

    Raises:
      SettingError: a setting out of its range, named; or as `plan_cycle` (a point out of
        reach, a site or setting out of range). NoPathError: as `plan_cycle`.

    Examples:
      >>> import jaxdp
      >>> from jaxdp.cycle import default_site, shortest_cycle
      >>> r = shortest_cycle(default_site(), [4.24, 0.0, 1.72], [4.13, 4.13, -0.2], steps=60,
      ...                    rel_tol=0.05)
      >>> r.found, r.move.ok, r.bang_bang <= r.tf_below < r.tf_min <= r.path_tf
      (True, True, True)
    """
    start = time.perf_counter()
    say = progress or (lambda text: None)
    rel_tol = validation.number("rel_tol", rel_tol, above=0, below=1)
    growth = validation.number("growth", growth, above=1)
    max_plans = validation.integer("max_plans", max_plans, 1)
    if max_tf is not None:
        max_tf = validation.number("max_tf", max_tf, above=0, unit="s")
    for name in ("tf", "check"):
        if name in move_options:
            raise validation.SettingError(
                name, f"shortest_cycle chooses {name} itself; give plan_cycle's other settings")
    steps = move_options.get("steps", 350)
    tried: list[tuple[float, CycleMove]] = []

    def attempt(tf, check):
        move = plan_cycle(site, pick, drop, params, tf=tf, check=check, **move_options)
        tried.append((float(move.tf), move))
        verdict = "ok" if move.ok else f"not ok ({', '.join(move.reasons)})"
        say(f"tf {move.tf:.4g} s: {verdict}")
        return move

    first = attempt(None, None)  # the path's own timing; its checks of every setting
    path_tf = first.tf
    top = max_tf if max_tf is not None else 3.0 * path_tf
    check = Check.with_step(1e-3, max(top, path_tf), steps)  # one judgement for every tf
    m = first.maneuver
    straight = Maneuver(m.q0, m.qf, m.tf, jnp.zeros_like(m.q0))
    bang_bang = float(time_bounds(straight, params).bang_bang)

    ok_tf, bad_tf = _bracket(tried, bang_bang)
    tf = path_tf
    while math.isinf(ok_tf) and len(tried) < max_plans and tf * growth <= top * (1 + 1e-12):
        tf = tf * growth
        attempt(tf, check)
        ok_tf, bad_tf = _bracket(tried, bang_bang)
    found = not math.isinf(ok_tf)
    while found and len(tried) < max_plans and ok_tf > bad_tf * (1 + rel_tol):
        attempt(math.sqrt(ok_tf * bad_tf), check)  # between them: no tf tried there yet
        ok_tf, bad_tf = _bracket(tried, bang_bang)
    return ShortestCycle(
        move=next(mv for t, mv in tried if mv.ok and t == ok_tf) if found else tried[-1][1],
        found=found, tf_min=ok_tf if found else math.nan, tf_below=bad_tf,
        bang_bang=bang_bang, path_tf=path_tf, tried_tf=tuple(t for t, _ in tried),
        tried_ok=tuple(mv.ok for _, mv in tried),
        tried_reasons=tuple(mv.reasons for _, mv in tried),
        seconds=time.perf_counter() - start)


def _bracket(tried: Sequence[tuple[float, CycleMove]], bang_bang: float) -> tuple[float, float]:
    """The bracket read off the verdicts judged (`tried`: (tf, move) each): the shortest tf
    judged ok (inf where none) and the longest tf judged not ok below it (the bang-bang bound
    where none is), whether the verdict is monotone in tf or not."""
    ok_tf = min((t for t, mv in tried if mv.ok), default=math.inf)
    bad_tf = max((t for t, mv in tried if not mv.ok and t < ok_tf), default=bang_bang)
    return ok_tf, bad_tf
