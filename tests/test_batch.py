"""Batch servo execution: MJX against C MuJoCo, per-case model parameters, input checks."""


import numpy as np
import pytest

pytest.importorskip("mujoco")

import jaxdp  # noqa: E402
from jaxdp.model.maneuvers import initial_state  # noqa: E402
from jaxdp.simulator.command import resample  # noqa: E402
from jaxdp.simulator.execute import ExecutionCases, execute  # noqa: E402
from jaxdp.simulator.servo import servo_gains, servo_model  # noqa: E402

P = jaxdp.CraneParams()


@pytest.fixture(scope="module")
def model():
    return servo_model(P)


def cases(model, names, masses, b5s, duration, tf=0.3):
    rows = []
    for name in names:
        m = jaxdp.maneuver(name)
        s = resample(jaxdp.plan_quintic(m, P, 350)[0], m, 60.0, duration=duration)
        x0 = np.asarray(initial_state(m))
        kp, kv = servo_gains(model, x0)
        rows.append((x0, np.asarray(s.q), np.asarray(s.qd), kp, kv))
    x0, q, qd, kp, kv = (np.stack(v) for v in zip(*rows))
    b = len(names)
    c = ExecutionCases(x0, q, qd, kp, kv, np.asarray(masses, float), np.asarray(b5s, float),
                       np.full(b, P.b6), np.full(b, tf))
    return c, np.asarray(s.t)


def test_mjx_equals_c_mujoco_with_per_case_payload_and_damping(model):
    # 0.6 s (600 physics steps): MJX on the CPU is slow; the two must agree to round-off.
    c, st = cases(model, "BC", [495.0, 1200.0], [P.b5, 2 * P.b5], duration=4.0)
    a = execute(model, c, st, 0.6, sim="mujoco", record_every=10)
    b = execute(model, c, st, 0.6, sim="mjx", record_every=10)
    assert a.x.shape == b.x.shape == (2, 61, 12)
    np.testing.assert_allclose(b.x, a.x, atol=1e-10)
    np.testing.assert_allclose(b.residual_sway, a.residual_sway, atol=1e-10)
    assert not a.diverged.any() and not b.diverged.any()
    # The two cases differ (the mass and damping reached the simulator).
    assert np.abs(a.x[0, -1, 8:] - a.x[1, -1, 8:]).max() > 1e-3


def test_per_case_payload_equals_a_model_built_with_that_mass(model):
    # Setting body_mass on a copy must equal building the model with m = 1200 kg.
    c, st = cases(model, "B", [1200.0], [P.b5], duration=4.0)
    a = execute(model, c, st, 2.0, sim="mujoco")
    heavy = servo_model(P._replace(m=1200.0))
    b = execute(heavy, c._replace(payload_mass=np.array([1200.0])), st, 2.0, sim="mujoco")
    np.testing.assert_allclose(a.x, b.x, atol=1e-12)


def test_residual_is_the_peak_after_tf(model):
    c, st = cases(model, "AB", [495.0, 495.0], [P.b5, P.b5], duration=6.0, tf=3.5)
    r = execute(model, c, st, 6.0, sim="mujoco")
    late = r.t >= 3.5 - 1e-9
    np.testing.assert_allclose(r.residual_sway, np.abs(r.x[:, late][:, :, [8, 10]]).max(axis=1))
    assert np.all(np.degrees(r.residual_sway) > 1.0)  # a quintic leaves degrees of sway


def test_bad_cases_are_named(model):
    c, st = cases(model, "B", [495.0], [P.b5], duration=4.0)
    with pytest.raises(ValueError, match="cases.payload_mass must be > 0"):
        execute(model, c._replace(payload_mass=np.array([0.0])), st, 1.0)
    with pytest.raises(ValueError, match=r"cases.q must have shape"):
        execute(model, c._replace(q=c.q[:, :-1]), st, 1.0)
    with pytest.raises(ValueError, match="cases.x0 must be finite"):
        execute(model, c._replace(x0=np.full((1, 12), np.nan)), st, 1.0)
    with pytest.raises(ValueError, match="sim must be one of"):
        execute(model, c, st, 1.0, sim="bullet")
