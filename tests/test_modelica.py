"""Issue #18, first part: the Modelica model of the plant (sctm_cosim/modelica/PPR.mo), compiled
by rumoca into a CasADi function, against the C plant and against tests/numpy_model.py.

The C side is ppr_plant_derivative of fmu_src/model/ppr.c, the function PPRPlant.fmu and the
switched controller integrate; the native library exports only the fitness, so ppr.c is compiled
here into a small shared library.  The Modelica model was written from the Lagrangian, the C code
through M^-1 by the adjugate, numpy through LAPACK's solve: three statements of eq. (1), (9), (10)
that must agree to 1e-12 at 1000 random states and forces, for Table 1 and random robots.
"""

from __future__ import annotations

import ctypes
import math
import sys
from pathlib import Path

import numpy as np
import pytest

import numpy_model as nm
from conftest import compile_shared
from sctm_cosim import modelica
from sctm_cosim.modelica import DEFAULT_PARAMETERS, PARAMETER_NAMES, STATE_NAMES, ModelicaError, plant_function

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = 1000
RTOL = 1e-12


class PPRParams(ctypes.Structure):
    """Mirror of PPRParams in fmu_src/model/ppr.h."""

    _fields_ = [(name, ctypes.c_double) for name in PARAMETER_NAMES]


@pytest.fixture(scope="module")
def c_plant(tmp_path_factory: pytest.TempPathFactory):
    """ppr_plant_derivative(params, F, z, dz) of fmu_src/model/ppr.c, through ctypes."""
    model = ROOT / "fmu_src" / "model"
    f = compile_shared(tmp_path_factory.mktemp("ppr"), "ppr_plant", [model / "ppr.c"], "-std=c99",
                       "-fno-math-errno").ppr_plant_derivative
    dp = ctypes.POINTER(ctypes.c_double)
    f.argtypes = [ctypes.POINTER(PPRParams), dp, dp, dp]
    f.restype = None

    def derivative(p: np.ndarray, u: np.ndarray, z: np.ndarray) -> np.ndarray:
        params, out = PPRParams(*p), np.zeros((len(z), 6))
        for i in range(len(z)):
            F, zi = (ctypes.c_double * 2)(*u[i]), (ctypes.c_double * 6)(*z[i])
            dz = (ctypes.c_double * 6)()
            f(ctypes.byref(params), F, zi, dz)
            out[i] = dz[:]
        return out

    return derivative


def random_inputs(rng: np.random.Generator, n: int = SAMPLES) -> tuple[np.ndarray, np.ndarray]:
    """States over a wide range (half the angles in [-pi, pi], half over +-5 turns; velocities
    +-5) and forces +-50 N."""
    z = np.empty((n, 6))
    z[:, :2] = rng.uniform(-10.0, 10.0, (n, 2))
    z[:, 2] = np.where(np.arange(n) % 2 == 0, rng.uniform(-math.pi, math.pi, n),
                       rng.uniform(-10 * math.pi, 10 * math.pi, n))
    z[:, 3:] = rng.uniform(-5.0, 5.0, (n, 3))
    return z, rng.uniform(-50.0, 50.0, (n, 2))


def random_robot(rng: np.random.Generator) -> np.ndarray:
    """A robot far from Table 1: masses, l_g and I over two decades, damping up to 1."""
    masses = np.exp(rng.uniform(math.log(0.1), math.log(10.0), 3))
    l_g, inertia = np.exp(rng.uniform(math.log(0.02), math.log(2.0))), np.exp(rng.uniform(math.log(1e-4), 0.0))
    return np.array([*masses, l_g, inertia, *rng.uniform(0.0, 1.0, 3)])


PARAMETER_SETS = [np.array(DEFAULT_PARAMETERS)] + [random_robot(np.random.default_rng(100 + k)) for k in range(4)]


def casadi_derivative(p: np.ndarray, u: np.ndarray, z: np.ndarray) -> np.ndarray:
    """The Modelica plant at every row of (z, u), in one mapped call."""
    f = plant_function().map(len(z))
    return np.asarray(f(z.T, u.T, np.tile(p[:, None], (1, len(z))))).T


def relative_difference(a: np.ndarray, b: np.ndarray) -> float:
    """Largest max_i |a_i - b_i| / max_i |b_i| over the samples, i over the accelerations q''
    (the velocities must match exactly: both copy them).

    Relative to the size of q'', not of each component: solving M q'' = F - h in floating point
    errs by about cond(M) eps |q''| in every component, so a component far smaller than the
    others (the x acceleration of an arm swinging fast) has no meaningful relative error of its
    own.  Elementwise, even the C and numpy plants differ by up to 4e-13 here; and rumoca forms
    each coefficient of M as residual(der = e_j) - residual(der = 0), which adds rounding of the
    order eps |F - h| (about 1e-14 of |q''| normwise, up to 7e-12 elementwise at cond(M) = 300).
    """
    assert np.array_equal(a[:, :3], b[:, :3])
    err = np.max(np.abs(a[:, 3:] - b[:, 3:]), axis=1) / np.max(np.abs(b[:, 3:]), axis=1)
    return float(np.max(err))


@pytest.mark.parametrize("k", range(len(PARAMETER_SETS)), ids=["table1"] + [f"random{k}" for k in range(4)])
def test_modelica_plant_equals_the_c_plant(c_plant, k):
    p = PARAMETER_SETS[k]
    z, u = random_inputs(np.random.default_rng(18 + k))
    diff = relative_difference(casadi_derivative(p, u, z), c_plant(p, u, z))
    print(f"parameter set {k}: max relative difference {diff:.3g}")
    assert diff <= RTOL


@pytest.mark.parametrize("k", range(len(PARAMETER_SETS)), ids=["table1"] + [f"random{k}" for k in range(4)])
def test_modelica_plant_equals_the_numpy_model(k):
    p = PARAMETER_SETS[k]
    robot = nm.Robot(**dict(zip(PARAMETER_NAMES, p)))
    z, u = random_inputs(np.random.default_rng(18 + k))
    numpy_dz = np.array([nm.plant_rhs(robot, u[i])(z[i]) for i in range(len(z))])
    assert relative_difference(casadi_derivative(p, u, z), numpy_dz) <= RTOL


def test_the_model_declares_table1_with_units_and_descriptions():
    import rumoca

    model = rumoca.Session(roots=[]).loads(modelica.model_path().read_text(), model=modelica.MODEL_NAME)
    for name, value in zip(PARAMETER_NAMES, DEFAULT_PARAMETERS):
        info = model.parameters[name]
        assert info.value == value == nm.TABLE1[name] and info.unit and info.description, name
    assert [v.name for v in model.states] == list(STATE_NAMES)
    assert all(v.unit and v.description for v in [*model.states, *model.inputs])
    assert model.inputs.names == ["fx", "fy"] and [v.unit for v in model.inputs] == ["N", "N"]


def test_the_function_has_the_documented_signature_and_is_cached():
    f = plant_function()
    assert (f.name_in(), f.name_out()) == (["z", "u", "p"], ["dz"])
    assert [f.size1_in(i) for i in range(3)] == [6, 2, 8] and f.size1_out(0) == 6
    assert plant_function() is f and plant_function(modelica.model_path()) is f


def test_a_model_declaring_its_variables_in_another_order_gives_the_same_function(tmp_path):
    """The argument order is the C plant's whatever order the .mo declares its parameters in."""
    text = modelica.model_path().read_text()
    first = next(line for line in text.splitlines() if "parameter Mass m_x" in line)
    last = next(line for line in text.splitlines() if "parameter RotationalDampingConstant" in line)
    swapped = text.replace(first, "@@").replace(last, first).replace("@@", last)
    (tmp_path / "PPR.mo").write_text(swapped)
    z, u = random_inputs(np.random.default_rng(5), 50)
    p = PARAMETER_SETS[1]
    f = plant_function(tmp_path / "PPR.mo").map(50)
    again = np.asarray(f(z.T, u.T, np.tile(p[:, None], (1, 50)))).T
    assert np.array_equal(again, casadi_derivative(p, u, z))


def test_a_broken_model_gives_rumocas_message(tmp_path):
    bad = tmp_path / "PPR.mo"
    bad.write_text(modelica.model_path().read_text().replace("der(x) = vx;", "der(x) = vx"))
    headline = r"could not compile .*PPR\.mo: PPR\.Manipulator could not be compiled"
    with pytest.raises(ModelicaError, match=headline) as e:
        plant_function(bad)
    line = 1 + next(i for i, t in enumerate(bad.read_text().splitlines()) if "der(x) = vx" in t)
    assert f"[{bad}:{line + 1}:5]" in str(e.value)   # the next token, der(y), with its line and column
    assert "further syntax errors follow" in str(e.value) and "unexpected `)`" not in str(e.value)   # no cascade

    bad.write_text(modelica.model_path().read_text().replace("der(theta) = omega;", "der(theta) = omegaa;"))
    with pytest.raises(ModelicaError, match="unresolved component reference: 'omegaa'"):
        plant_function(bad)


def test_a_model_rumoca_compiles_but_casadi_cannot_take_is_refused_clearly(tmp_path):
    """rumoca's CasADi target takes no algebraic variable, even an explicit one."""
    bad = tmp_path / "PPR.mo"
    text = modelica.model_path().read_text()
    energy = "    Real T \"Kinetic energy\";\n  equation\n    T = 0.5*I*omega^2;\n"
    bad.write_text(text.replace("  equation\n", energy, 1))
    with pytest.raises(ModelicaError, match="residual_equations") as e:
        plant_function(bad)
    assert "no algebraic variable" in str(e.value)


def test_another_model_is_not_taken_for_the_plant(tmp_path):
    other = tmp_path / "PPR.mo"
    other.write_text(modelica.model_path().read_text().replace("d_theta", "c_theta"))
    with pytest.raises(ModelicaError, match="is not the PPR plant: its parameters are .*c_theta"):
        plant_function(other)


def test_without_rumoca_the_error_names_the_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "rumoca", None)   # import rumoca now raises ImportError
    copy = tmp_path / "PPR.mo"
    copy.write_text(modelica.model_path().read_text() + "\n// not in the cache\n")
    with pytest.raises(ImportError, match=r"pip install sctm-cosim\[bound\]"):
        plant_function(copy)
