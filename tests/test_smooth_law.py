"""The continuous closed loop (docs/FIDELITY.md): PPRSCTM's dls_lambda (damped least squares
at every state) and smooth_limit (F / sqrt(1 + (F / f_max)^2) instead of the clip), checked
against numpy's law, and the property they are for: RK4 converges on the closed loop at its
fourth order, where the exact law and the clip cost it that order."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import numpy_model as nm
from conftest import run
from sctm_cosim.evaluation import Evaluator
from sctm_cosim.scenario import ScenarioError, parse_scenario

STATE = ["x", "y", "theta", "vx", "vy", "omega"]
DT = 0.01
# Law 3 from near its singularity (cos theta = 0) with the arm swinging through it: the steep
# passage where fixed-step RK4 at 0.01 s is least accurate.
START = np.array([0.5, 0.5, 1.3, 0.2, -0.3, 3.0])
SMOOTH = nm.Servo(dls_lambda=0.1, smooth_limit=True)


def setup_values(servo: nm.Servo, start, law: int, **extra) -> dict:
    return {**nm.Robot().as_dict(), **dict(zip(["x0", "y0", "theta0", "vx0", "vy0", "omega0"], map(float, start))),
            "step_size": DT, "sample_period": DT, **servo.fmu_values(), "controller": law, **extra}


def numpy_rk4(servo: nm.Servo, start, law: int, h: float, n_samples: int) -> np.ndarray:
    """numpy's closed loop by fixed-step RK4 at step h, the state at every 0.01 s sample."""
    rhs = nm.closed_loop_rhs(nm.Robot(), servo, law)
    per = round(DT / h)
    z, out = np.array(start, dtype=float), []
    for _ in range(n_samples):
        for _ in range(per):
            z = nm.rk4(rhs, z, h)
        out.append(z.copy())
    return np.array(out)


@pytest.fixture(scope="module")
def reference() -> np.ndarray:
    """The 1 s solution by numpy RK4 at 1e-4 s (its own error is below 1e-10 here)."""
    return numpy_rk4(SMOOTH, START, 3, 1e-4, 100)


def fmu_rows(sctm, servo, law, n=100, **extra) -> np.ndarray:
    with sctm.instantiate() as inst:
        rows = run(inst, setup_values(servo, START, law, **extra), DT, n, record=STATE)
    return np.array(rows)


def test_smooth_limit_follows_numpy(sctm):
    """smooth_limit with dls_lambda, fixed-step RK4: the FMU equals numpy's RK4 of the same
    law to 1e-9 relative, and every force stays strictly inside +-f_max."""
    rows = fmu_rows(sctm, SMOOTH, 3)
    ref = numpy_rk4(SMOOTH, START, 3, DT, 100)
    assert np.max(np.abs(rows - ref) / (1 + np.abs(ref))) < 1e-9
    forces = [nm.law_force(nm.Robot(), SMOOTH, z, 3) for z in ref]
    assert np.abs(forces).max() < SMOOTH.f_max


@pytest.mark.parametrize("law", [1, 3])
def test_faded_damping_follows_numpy_and_is_exact_where_the_law_is_well_conditioned(sctm, law):
    """dls_sigma = 0.2 with lambda 0.25 (Case 1's setting): the FMU equals numpy's faded law to
    1e-9 relative through law 3's singularity; law 1, whose smaller singular value never falls
    below 0.55, keeps its exact force to 1e-5 relative, while lambda 0.25 without the fade
    changes it by more than 1 %."""
    faded = nm.Servo(dls_lambda=0.25, dls_sigma=0.2, smooth_limit=True)
    rows = fmu_rows(sctm, faded, law)
    ref = numpy_rk4(faded, START, law, DT, 100)
    assert np.max(np.abs(rows - ref) / (1 + np.abs(ref))) < 1e-9
    if law == 1:
        exact, flat = nm.Servo(smooth_limit=True), nm.Servo(dls_lambda=0.25, smooth_limit=True)
        for z in ref[::10]:
            f, fe, ff = (nm.law_force(nm.Robot(), s, z, 1) for s in (faded, exact, flat))
            assert np.abs(f - fe).max() <= 1e-5 * np.abs(fe).max()
            assert np.abs(ff - fe).max() > 1e-2 * np.abs(fe).max()


def test_fixed_step_rk4_converges_at_fourth_order_on_the_smooth_loop(reference):
    """With the continuous law and the smooth limit the closed loop is smooth, so RK4's error
    falls about 16 times per halving of the step. The exact law with the clip through the same
    passage (law 3 swinging through cos theta = 0) loses that order: its error at 0.01 s is
    over 10 times larger and falls less than 4 times per halving."""
    e1 = np.abs(numpy_rk4(SMOOTH, START, 3, DT, 100) - reference).max()
    e2 = np.abs(numpy_rk4(SMOOTH, START, 3, DT / 2, 100) - reference).max()
    assert e1 > 1e-9 and 10.0 < e1 / e2 < 24.0, (e1, e2)
    exact = nm.Servo()
    ref = numpy_rk4(exact, START, 3, 1e-4, 100)
    x1 = np.abs(numpy_rk4(exact, START, 3, DT, 100) - ref).max()
    x2 = np.abs(numpy_rk4(exact, START, 3, DT / 2, 100) - ref).max()
    assert x1 > 10 * e1 and x1 / x2 < 4.0, (x1, x2)


# ------------------------------------------------------------------ scenario and check


def test_a_bad_smooth_limit_names_the_field(case1):
    data = case1.to_dict()
    data["controller"]["smooth_limit"] = 1
    with pytest.raises(ScenarioError, match=r"controller\.smooth_limit"):
        parse_scenario(data, "test.toml")


def test_smooth_fields_round_trip_and_reach_the_evaluator(case1):
    data = case1.to_dict()
    data["controller"] |= {"dls_lambda": [0.1, 0.1, 0.1], "smooth_limit": False}
    s = parse_scenario(data, "test.toml")
    assert parse_scenario(s.to_dict()) == dataclasses.replace(s, source="<string>")
    genes = np.full(s.gene_count, 3)
    with Evaluator(s) as ev, Evaluator(case1) as plain:
        assert ev.evaluate(genes).final_state != plain.evaluate(genes).final_state
