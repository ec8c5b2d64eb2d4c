"""The whole LNT plan as one Pallas kernel (jaxdp.experimental.pallas_plan), run in the Pallas
interpreter on the CPU in float64, against the XLA planner: the same plan (inputs, both
rollouts) and the same grid-check residual sway, with initial sway and a payload per case;
`PlannerConfig(kernel="pallas")` through `jaxdp.plan` (a loop of single maneuvers) and
`jaxdp.plan_batch` (vmap); the kernel's lane-wise model pieces against the model's; the Triton
lowering of the kernel (the IR, built on the CPU); bad settings refused.

Interpreted, the kernel compiles in about 30 s a batch size: the tests share two sizes."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdp
from jaxdp.experimental import pallas_plan as pk
from jaxdp.fleet.batch import plan_batch
from jaxdp.fleet.scenarios import random_scenarios
from jaxdp.metrics import measure
from jaxdp.model import state
from jaxdp.model.dynamics import sway_forcing
from jaxdp.planning.linearize import structured_step_jacobians
from jaxdp.validation import SettingError

P = jaxdp.CraneParams()
N = 40
CONFIG = jaxdp.PlannerConfig(steps=N, method="lnt")
TOL = 1e-9  # float64; measured 1e-15 (tests/ and docs/performance.md)


def _xla_reference(m, mass, config=CONFIG):
    """The XLA plan of each case and its grid check (the plan's and the quintic's rollouts
    measured with `pallas_plan.GRID_CHECK`, as `plan_batch` judges where the check's step is
    the planner's)."""

    def one(mm, w):
        p = P._replace(m=w)
        dp = jaxdp.plan(mm, p, config)
        res = measure(dp.xs, dp.us, mm, p, pk.GRID_CHECK)[0].residual_sway
        qres = measure(dp.nominal_xs, dp.nominal_us, mm, p, pk.GRID_CHECK)[0].residual_sway
        return dp, res, qres

    return jax.vmap(one)(m, mass)


@pytest.fixture(scope="module")
def batch():
    """Four random maneuvers (initial sway, payloads of their own), kernel and XLA."""
    sc = random_scenarios(4, seed=3)
    m = sc.maneuver
    out = pk.plan_batch_pallas(m, P._replace(m=sc.payload_mass), CONFIG, interpret=True)
    return sc, out, _xla_reference(m, sc.payload_mass)


def test_kernel_plan_equals_the_xla_plan(batch):
    sc, out, (ref, _, _) = batch
    assert float(jnp.abs(sc.maneuver.sway0).max()) > 0.01  # the cases start swinging
    assert len(set(np.asarray(sc.payload_mass).tolist())) == 4
    assert out.us.shape == (4, N, 4) and out.xs.shape == (4, N + 1, 12)
    for got, want in ((out.us, ref.us), (out.xs, ref.xs), (out.nominal_us, ref.nominal_us),
                      (out.nominal_xs, ref.nominal_xs)):
        np.testing.assert_allclose(got, want, rtol=0, atol=TOL)
    # the plan is a real correction of the quintic, not the quintic again
    assert float(jnp.abs(out.us - out.nominal_us).max()) > 1e-2


def test_kernel_grid_check_equals_measure(batch):
    _, out, (_, res, qres) = batch
    np.testing.assert_allclose(out.residual_sway, res, rtol=0, atol=TOL)
    np.testing.assert_allclose(out.quintic_residual_sway, qres, rtol=0, atol=TOL)
    assert bool(jnp.all(out.residual_sway < out.quintic_residual_sway))


def test_plan_with_kernel_pallas_loop_and_plan_batch(batch):
    """`jaxdp.plan(..., PlannerConfig(kernel="pallas"))` one maneuver at a time (a loop) gives
    the XLA plans, and `plan_batch` with the kernel (`jaxdp.plan` under vmap: the batching
    rule sends the cases to the batched kernel together) gives the loop's plans, judged by
    the XLA check (finite; less residual sway than the quintic)."""
    sc, out, (ref, _, _) = batch
    config = CONFIG._replace(kernel="pallas")
    loop = [jaxdp.plan(jax.tree.map(lambda a: a[i], sc.maneuver),
                       P._replace(m=sc.payload_mass[i]), config) for i in range(4)]
    for i, dp in enumerate(loop):
        assert dp.us.shape == (N, 4) and bool(dp.finite) and bool(dp.valid)
        for field in ("us", "xs", "nominal_us", "nominal_xs", "cost", "terminal_error", "h"):
            np.testing.assert_allclose(getattr(dp, field), getattr(ref, field)[i], rtol=1e-12,
                                       atol=TOL, err_msg=field)
        assert int(dp.iterations) == 1 and bool(dp.converged)
    got = plan_batch(sc, config, P, check_dt=0.02, keep_plans=True, progress=False)
    np.testing.assert_allclose(got.us, np.stack([dp.us for dp in loop]), rtol=0, atol=1e-12)
    np.testing.assert_allclose(got.us, out.us, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got.terminal_error, ref.terminal_error[:, -1], rtol=1e-9,
                               atol=TOL)
    assert not np.isin(got.status, (1, 2, 3)).any()  # valid, finite plans and simulations
    assert (got.residual_sway < got.quintic_residual_sway).all()


def test_lane_model_pieces_equal_the_model():
    """The kernel's tuple-of-lanes forcing and structured step Jacobian rows against
    `sway_forcing` and `structured_step_jacobians` (no kernel: plain JAX on (B,) lanes)."""
    sc = random_scenarios(5, seed=1)
    key = jax.random.split(jax.random.PRNGKey(0), 4)
    q = sc.maneuver.q0
    qd = 0.2 * jax.random.normal(key[0], (5, 4))
    u = 0.3 * jax.random.normal(key[1], (5, 4))
    sway = jnp.concatenate([sc.maneuver.sway0[:, :2], 0.1 * jax.random.normal(key[2], (5, 2))],
                           axis=1)
    h = jnp.full(5, 0.013)
    cols = lambda a: tuple(a[:, j] for j in range(a.shape[1]))

    @jax.jit
    def lane_pieces(lanes):  # (5, 8) forcing and (5, 4, 16) sway rows of [A | B]
        f = jnp.stack(pk._forcing(cols(q), cols(qd), cols(u), lanes), axis=1)
        rows = pk._sway_rows(cols(sway), cols(q), cols(qd), cols(u), h, lanes)
        return f, jnp.stack([jnp.stack([pk._lane(v, h) for v in row], axis=1) for row in rows],
                            axis=1)

    for hinge in ("paper", "physical"):
        p = P.with_hinge(hinge)
        f, got = lane_pieces(p._replace(**{f: jnp.full(5, float(getattr(p, f)))
                                           for f in pk.PARAM_FIELDS}))
        np.testing.assert_allclose(f, jax.vmap(sway_forcing, in_axes=(0, 0, 0, None))(q, qd, u, p),
                                   rtol=0, atol=1e-14)
        x = state.make_state(q, qd, sway)
        A, B = jax.vmap(lambda x_, u_, h_: structured_step_jacobians(x_, u_, h_, p))(x, u, h)
        np.testing.assert_allclose(got, jnp.concatenate([A, B], axis=2)[:, 8:], rtol=0,
                                   atol=1e-13)


def test_kernel_lowers_to_triton():
    """The kernel's Triton IR is built (on the CPU, for a CUDA target): every primitive it
    uses has a Triton lowering. Compiling that IR to PTX and running it needs a GPU."""
    try:
        from jax._src.pallas.triton import pallas_call_registration  # noqa: F401
        from jax._src.pallas.triton.lowering import LoweringError
    except ImportError as e:  # a jaxlib without the Triton dialect
        pytest.skip(f"no Triton lowering in this jaxlib: {e}")
    f = lambda c, p: pk.plan_kernel(c, p, steps=N, penalty=1e6, block=64)
    spec = (jax.ShapeDtypeStruct((13, 128), jnp.float32),
            jax.ShapeDtypeStruct((14, 128), jnp.float32))
    try:
        text = jax.jit(f).trace(*spec).lower(lowering_platforms=("cuda",)).as_text()
    except LoweringError:
        raise
    except Exception as e:  # e.g. a jaxlib that compiles the IR at lowering time needs a GPU
        pytest.skip(f"Triton IR not built on this machine: {type(e).__name__}: {e}"[:300])
    assert "triton" in text


def test_bad_kernel_settings_are_refused():
    with pytest.raises(SettingError, match=r"kernel must be one of \('xla', 'pallas'\)"):
        jaxdp.PlannerConfig(method="lnt", kernel="cuda").validate()
    bad = [dict(method="iterated"), dict(method="lcsi"), dict(solver="riccati"),
           dict(parallel=True), dict(discretization="euler"), dict(substeps=2)]
    for fields in bad:
        config = jaxdp.PlannerConfig(**{"method": "lnt", "kernel": "pallas", **fields})
        with pytest.raises(SettingError, match="kernel='pallas'.*needs method='lnt'") as e:
            config.validate()
        assert e.value.name == "kernel"
        with pytest.raises(SettingError):
            jaxdp.plan(jaxdp.maneuver("A"), P, config)
    for ok in (dict(), dict(discretization="rk4-structured"), dict(fused=True)):
        jaxdp.PlannerConfig(**{"method": "lnt", "kernel": "pallas", **ok}).validate()
    cases, cols = jnp.zeros((13, 8)), jnp.zeros((14, 8))
    with pytest.raises(ValueError, match="block must be a power of two"):
        pk.plan_kernel(cases, cols, steps=N, penalty=1e6, block=3, interpret=True)
    with pytest.raises(ValueError, match="multiple of block"):
        pk.plan_kernel(cases, cols, steps=N, penalty=1e6, block=16, interpret=True)
    with pytest.raises(ValueError, match="cases must have shape"):
        pk.plan_kernel(cases[:12], cols, steps=N, penalty=1e6, block=4, interpret=True)
    with pytest.raises(ValueError, match="check.substeps must be 1"):
        pk.plan_kernel(cases, cols, steps=N, penalty=1e6, block=4, interpret=True,
                       check=jaxdp.Check(substeps=2))
