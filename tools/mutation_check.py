"""A small mutation check of the core modules: each mutant below is applied to a temporary
copy of the repository, the tests named for it run there, and the mutant is reported caught
(some test failed) or survived (every test passed). Run by hand:

    .venv/bin/python tools/mutation_check.py              # every mutant, ~15-25 min on 2 cores
    .venv/bin/python tools/mutation_check.py --list
    .venv/bin/python tools/mutation_check.py --only closed-loop-sign hold-window

The copy is of the last commit (`git archive HEAD`; `--worktree` copies the tracked files as
they are on disk instead), so uncommitted work elsewhere in the checkout does not leak in. The
tests run serially (no xdist) in float64 on the CPU under the root conftest.py, sharing the
tests' persistent compile cache. A mutant whose text is no longer in its file is reported
"stale" (the code moved on: update the list). Exit status 0 when every mutant not marked
`expected="survives"` is caught.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from typing import NamedTuple

ROOT = pathlib.Path(__file__).resolve().parent.parent


class Mutant(NamedTuple):
    name: str
    path: str  # relative to the repository root
    old: str  # must occur exactly once in the file
    new: str
    tests: tuple[str, ...]  # pytest node ids, relative to the root
    why: str = ""  # for a mutant expected to survive: why no test can tell
    expected: str = "caught"  # or "survives"


GAUSS_NEWTON = (
    "tests/test_planner.py::test_iterated_step_equals_a_dense_gauss_newton_solve",
    "tests/test_planner.py::test_closed_loop_trial_applies_the_riccati_policy_on_the_nonlinear_model",
    "tests/test_planner.py::test_iterated_plan_beats_full_gauss_newton_steps_with_closed_loop_trials",
)

MUTANTS = [
    # -- the list of "tests that can fail" --
    Mutant("lcsi-from-rest", "jaxdp/planning/planner.py",
           "jnp.zeros_like(us_hat), -x_goal, x0, h,",
           "jnp.zeros_like(us_hat), -x_goal, zero, h,",
           ("tests/test_planner.py::test_lcsi_plans_from_the_initial_sway",)),
    Mutant("closed-loop-sign", "jaxdp/planning/planner.py",
           "u = u_hat + alpha * k_ + K_ @ (s * (x - x_hat))",
           "u = u_hat + alpha * k_ - K_ @ (s * (x - x_hat))",
           (*GAUSS_NEWTON,)),
    Mutant("peak-plain-max", "jaxdp/metrics.py",
           "return jnp.maximum(jnp.max(a, axis=0), jnp.max(refined, axis=0, initial=-jnp.inf))",
           "return jnp.max(a, axis=0)",
           ("tests/test_metrics.py",)),
    Mutant("hold-window", "jaxdp/metrics.py",
           "HOLD_TIME = 6.0", "HOLD_TIME = 1.0",
           ("tests/test_metrics.py",)),
    Mutant("hinge-damper-sign", "jaxdp/model/dynamics.py",
           "damped_rate5 = th5d - p.hinge_coupling * pitch_rate",
           "damped_rate5 = th5d + p.hinge_coupling * pitch_rate",
           ("tests/test_dynamics.py",)),
    Mutant("iterated-stops-after-one-step", "jaxdp/planning/planner.py",
           "return xs_new, us_new, J_new, accept & ~converged, converged, count + 1",
           "return xs_new, us_new, J_new, jnp.array(False), converged, count + 1",
           ("tests/test_planner.py::test_iterated_converges_and_its_first_step_is_lnt_or_better",
            *GAUSS_NEWTON)),
    Mutant("stall-called-converged", "jaxdp/planning/planner.py",
           "                                     stationary)",
           "                                     lambda: jnp.array(True))",
           ("tests/test_verdicts.py::test_a_loop_that_stalls_on_garbage_is_not_converged",)),
    Mutant("lcsi-always-converged", "jaxdp/planning/planner.py",
           "converged = _within_tol(previous - cost[-1], cost[-1], config.tol)",
           "converged = jnp.array(True)",
           ("tests/test_verdicts.py::"
            "test_one_pass_is_not_called_converged_when_the_cost_was_still_falling",)),
    Mutant("status-ignores-validity", "jaxdp/fleet/batch.py",
           "conditions = (~valid, ~plan_finite,",
           "conditions = (jnp.array(False), ~plan_finite,",
           ("tests/test_verdicts.py::test_the_batch_status_judges_the_result",)),
    # -- the planner --
    Mutant("no-closed-loop-trials", "jaxdp/planning/planner.py",
           "if step.K is not None:  # the Riccati solver's gains",
           "if False:  # the Riccati solver's gains",
           (*GAUSS_NEWTON,)),
    Mutant("line-search-full-steps-only", "jaxdp/planning/planner.py",
           "_LINE_SEARCH = tuple(0.5**i for i in range(8))",
           "_LINE_SEARCH = (1.0,)",
           (*GAUSS_NEWTON, "tests/test_planner.py::"
            "test_iterated_below_a_thousandth_of_quintic_within_5_iterations"),
           why="on the tests' cases (A, B, C, the Gauss-Newton case) a full step, open or "
               "closed loop, is the one accepted at every pass; shorter ones matter on harder "
               "cases, which the targeted tests do not hold", expected="survives"),
    Mutant("effort-weight-h-squared", "jaxdp/planning/planner.py",
           'return h if config.effort == "integral" else jnp.ones_like(h)',
           'return h * h if config.effort == "integral" else jnp.ones_like(h)',
           ("tests/test_planner.py::test_effort_sum_with_scaled_penalty_is_the_same_problem",
            *GAUSS_NEWTON)),
    Mutant("lnt-offset-dropped", "jaxdp/planning/planner.py",
           "dus = _lq_pass(model, x_start, u_start, u_start - ubar,",
           "dus = _lq_pass(model, x_start, u_start, 0 * u_start,",
           ("tests/test_planner.py::test_lnt_and_lcsi_damp_maneuver_a",
            "tests/test_planner.py::test_effort_sum_with_scaled_penalty_is_the_same_problem",
            "tests/test_replan.py"),
           why="the offset is zero from the quintic (LNT's cold start); the replanner warm-"
               "starts LNT, where dropping it moves the effort's reference from the quintic to "
               "the warm start: the plans still damp the sway, and no test pins the minimiser",
           expected="survives"),
    # -- the LQ solvers --
    Mutant("riccati-gain-sign", "jaxdp/planning/lq/riccati.py",
           "W_new = H1 + H2 @ K  # eq. 21", "W_new = H1 - H2 @ K  # eq. 21",
           ("tests/test_lqr.py",)),
    Mutant("riccati-no-symmetrize", "jaxdp/planning/lq/riccati.py",
           "    W_new = 0.5 * (W_new + W_new.T)\n", "",
           ("tests/test_lqr.py", *GAUSS_NEWTON),
           why="an equivalent mutant in float64: W stays symmetric to rounding without it "
               "(the symmetrization guards float32 over long horizons)", expected="survives"),
    Mutant("riccati-value-constant", "jaxdp/planning/lq/riccati.py",
           "+ 0.5 * h5 @ k\n", "- 0.5 * h5 @ k\n",
           ("tests/test_lqr.py",)),
    Mutant("gramian-offset-sign", "jaxdp/planning/lq/gramian.py",
           'r = e - jnp.einsum("kil,kl->i", G, d)', 'r = e + jnp.einsum("kil,kl->i", G, d)',
           ("tests/test_gramian.py", *GAUSS_NEWTON)),
    Mutant("gramian-start-sign", "jaxdp/planning/lq/gramian.py",
           "r = r + phi_start @ z0", "r = r - phi_start @ z0",
           ("tests/test_gramian.py",
            "tests/test_planner.py::test_lcsi_plans_from_the_initial_sway")),
    # -- the metrics --
    Mutant("peak-refines-minima", "jaxdp/metrics.py",
           "is_peak = (mid >= left) & (mid >= right) & (curvature < 0)",
           "is_peak = (curvature < 0)",
           ("tests/test_metrics.py", "tests/test_sim.py")),
    Mutant("terminal-error-from-start", "jaxdp/metrics.py",
           "terminal_joint_error=jnp.abs(state.joints(xs[-1]) - maneuver.qf)",
           "terminal_joint_error=jnp.abs(state.joints(xs[-1]) - maneuver.q0)",
           ("tests/test_planner.py::test_iterated_below_a_thousandth_of_quintic_within_5_"
            "iterations",)),
    Mutant("window-skips-tf", "jaxdp/metrics.py",
           "window = jnp.concatenate([state.sway_angles(xs[-1:]), state.sway_angles(hold)], "
           "axis=0)",
           "window = state.sway_angles(hold)",
           ("tests/test_metrics.py",)),
    # -- the dynamics --
    Mutant("th6-damper-sign", "jaxdp/model/dynamics.py",
           "th6dd = -(p.b6 * th6d + rest6) / inertia6",
           "th6dd = -(-p.b6 * th6d + rest6) / inertia6",
           ("tests/test_dynamics.py",)),
    Mutant("coriolis-factor", "jaxdp/model/dynamics.py",
           "- 2.0 * p.l2 * c5 * c6 * th1d * th6d",
           "- 1.0 * p.l2 * c5 * c6 * th1d * th6d",
           ("tests/test_dynamics.py",)),
    Mutant("gravity-sign-th6", "jaxdp/model/dynamics.py",
           "+ c5 * s6 * (zdd + p.g)", "+ c5 * s6 * (zdd - p.g)",
           ("tests/test_dynamics.py",)),
    Mutant("euler-jacobian-step", "jaxdp/planning/linearize.py",
           "return jnp.eye(x.shape[-1], dtype=x.dtype) + h * fx, h * fu  # eq. 35",
           "return jnp.eye(x.shape[-1], dtype=x.dtype) + h * fx, 0.5 * h * fu  # eq. 35",
           ("tests/test_linearize.py",)),
]


def copy_repository(dest: pathlib.Path, worktree: bool) -> None:
    """The last commit (or the tracked files as on disk) into `dest`."""
    if worktree:
        files = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, check=True,
                               capture_output=True).stdout.decode().split("\0")
        for f in filter(None, files):
            src = ROOT / f
            if src.is_file():
                (dest / f).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(src, dest / f)
        return
    archive = dest / "head.tar"
    subprocess.run(["git", "archive", "-o", str(archive), "HEAD"], cwd=ROOT, check=True)
    with tarfile.open(archive) as tar:
        tar.extractall(dest, filter="data")
    archive.unlink()


def run_tests(copy: pathlib.Path, tests, timeout: int) -> tuple[int, float, str]:
    env = dict(os.environ, PYTHONPATH=str(copy), JAX_PLATFORMS="cpu")
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-o", "addopts=", "-p",
           "no:cacheprovider", *tests]
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, cwd=copy, env=env, capture_output=True, text=True,
                              timeout=timeout)
    except subprocess.TimeoutExpired:
        return -1, time.perf_counter() - t0, "timeout"
    lines = [l for l in proc.stdout.splitlines() if l.strip()]
    return proc.returncode, time.perf_counter() - t0, lines[-1] if lines else proc.stderr[-300:]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", nargs="+", metavar="NAME", help="these mutants only")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--worktree", action="store_true",
                    help="copy the tracked files as on disk, not the last commit")
    ap.add_argument("--timeout", type=int, default=900, help="seconds per mutant's tests")
    args = ap.parse_args(argv)
    chosen = [m for m in MUTANTS if not args.only or m.name in args.only]
    if args.only and len(chosen) != len(set(args.only)):
        known = {m.name for m in MUTANTS}
        ap.error(f"unknown mutants: {sorted(set(args.only) - known)}")
    if args.list:
        for m in chosen:
            print(f"{m.name:32s} {m.path:32s} {' '.join(m.tests)}")
        return 0

    failed_expectations = 0
    with tempfile.TemporaryDirectory(prefix="jaxdp-mutants-") as tmp:
        copy = pathlib.Path(tmp)
        copy_repository(copy, args.worktree)
        where = subprocess.run([sys.executable, "-c", "import jaxdp; print(jaxdp.__file__)"],
                               cwd=copy, env=dict(os.environ, PYTHONPATH=str(copy)),
                               capture_output=True, text=True, check=True).stdout.strip()
        if not where.startswith(str(copy)):
            sys.exit(f"the copy's tests would import {where}, not the copy's jaxdp")
        print(f"{'mutant':32s} {'result':9s} {'seconds':>7s}  last line of pytest")
        for m in chosen:
            target = copy / m.path
            original = target.read_text()
            if original.count(m.old) != 1:
                print(f"{m.name:32s} {'stale':9s} {0:7.0f}  text found "
                      f"{original.count(m.old)} times in {m.path}", flush=True)
                failed_expectations += 1
                continue
            target.write_text(original.replace(m.old, m.new))
            try:
                rc, seconds, last = run_tests(copy, m.tests, args.timeout)
            finally:
                target.write_text(original)
            result = "survived" if rc == 0 else "caught"
            if (result == "caught") != (m.expected == "caught"):
                failed_expectations += 1
            note = f"  ({m.why})" if result == "survived" and m.why else ""
            print(f"{m.name:32s} {result:9s} {seconds:7.0f}  {last}{note}", flush=True)
    return 1 if failed_expectations else 0


if __name__ == "__main__":
    sys.exit(main())
