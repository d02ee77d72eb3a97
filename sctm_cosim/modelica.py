"""The PPR plant from its Modelica model, as a CasADi function.

``sctm_cosim/modelica/PPR.mo`` states the robot's dynamics a second time, from
its Lagrangian, independently of the C plant in ``fmu_src/model/ppr.c``.
rumoca compiles it into a CasADi function of the state derivative, which the
optimisation side (the relaxed bound of issue #18) can differentiate, and which
``tests/test_modelica.py`` checks against the C plant.  The model ships inside
the package, next to this module, as the FMUs do in ``sctm_cosim/fmus``.

rumoca and casadi are optional: ``pip install sctm-cosim[bound]``.
"""

from __future__ import annotations

import functools
import importlib
from pathlib import Path
from typing import TYPE_CHECKING

from sctm_cosim.fmus import package_file

if TYPE_CHECKING:
    import casadi

MODEL_NAME = "PPR.Manipulator"
"""The model compiled from the ``.mo`` file."""
STATE_NAMES = ("x", "y", "theta", "vx", "vy", "omega")
"""z, in the order of the C plant's state (and of the FMUs' outputs)."""
INPUT_NAMES = ("fx", "fy")
"""u: the forces on the X and Y carriages."""
PARAMETER_NAMES = ("m_x", "m_y", "m", "l_g", "I", "d_x", "d_y", "d_theta")
"""p, in the order of the C struct PPRParams (fmu_src/model/ppr.h)."""
DEFAULT_PARAMETERS = (0.5, 0.8, 0.5, 0.2, 6.7e-3, 0.001, 0.001, 0.01)
"""Table 1 of the paper, in PARAMETER_NAMES order (the FMUs' start values)."""
_INSTALL_HINT = "pip install sctm-cosim[bound]"
_UNSUPPORTED_HINT = ("\n(rumoca's CasADi target takes a model of states, inputs and parameters only: no "
                     "algebraic variable, no output that is not a state, no parameter bound to others)")


class ModelicaError(RuntimeError):
    """The Modelica model did not compile, or it is not the PPR plant; the message says why."""


def model_path() -> Path:
    """The shipped ``PPR.mo``: next to this module, or in the installed distribution."""
    path = package_file("modelica/PPR.mo")
    if path is None:
        raise FileNotFoundError("sctm_cosim/modelica/PPR.mo is missing from the package")
    return path


def plant_function(path: str | Path | None = None) -> casadi.Function:
    """The plant's state derivative compiled from a Modelica model.

    ``path`` names the ``.mo`` file (the shipped ``PPR.mo`` if None); it must
    define ``PPR.Manipulator`` with the states, inputs and parameters named in
    STATE_NAMES, INPUT_NAMES and PARAMETER_NAMES.  Returns the CasADi Function
    ``ppr_plant(z[6], u[2], p[8]) -> dz[6]`` with

    * z = (x, y, theta, vx, vy, omega) [m, m, rad, m/s, m/s, rad/s],
    * u = (fx, fy) [N],
    * p = (m_x, m_y, m, l_g, I, d_x, d_y, d_theta), the order of the C plant's
      PPRParams (Table 1: ``DEFAULT_PARAMETERS``),

    whatever order the model declares them in.  The compile (about 0.2 s) is
    cached on the file's text, so an edited file is compiled again.

    Raises ImportError (naming the extra to install) without rumoca or casadi,
    and ModelicaError with rumoca's message if the model does not compile.
    """
    file = Path(path) if path is not None else model_path()
    return _compile(file.read_text(encoding="utf-8"), str(file))


def _import_rumoca() -> None:
    """Fail with the install command if the optional compiler or CasADi is missing."""
    try:
        for name in ("casadi", "rumoca"):
            importlib.import_module(name)
    except ImportError as exc:
        raise ImportError(f"the Modelica plant needs rumoca and casadi ({exc.name} is missing): "
                          f"{_INSTALL_HINT}") from exc


@functools.lru_cache(maxsize=8)
def _compile(source: str, filename: str) -> casadi.Function:
    """rumoca's CasADi export of ``source``, reordered to (z, u, p) -> dz."""
    _import_rumoca()
    import casadi
    import rumoca

    try:
        # loads(), not load(): load() also reads every sibling .mo file as part of the package.
        export = rumoca.Session(roots=[]).loads(source, model=MODEL_NAME).to_casadi()
    except (rumoca.RumocaError, RuntimeError) as exc:
        hint = _UNSUPPORTED_HINT if "unsupported-feature" in str(exc) else ""
        raise ModelicaError(f"rumoca {rumoca.version()} could not compile {filename}: "
                            f"{_describe(exc, source, filename)}{hint}") from exc
    _check_names(export.state_names, STATE_NAMES, "states", filename)
    _check_names(export.input_names, INPUT_NAMES, "inputs", filename)
    _check_names(export.parameter_names, PARAMETER_NAMES, "parameters", filename)
    z, u, p = casadi.SX.sym("z", 6), casadi.SX.sym("u", 2), casadi.SX.sym("p", 8)

    def pick(vector: casadi.SX, ours: tuple[str, ...], theirs: list[str]) -> casadi.SX:
        return casadi.vertcat(*[vector[ours.index(name)] for name in theirs])

    xdot = export.rhs(0.0, pick(z, STATE_NAMES, export.state_names), pick(u, INPUT_NAMES, export.input_names),
                      pick(p, PARAMETER_NAMES, export.parameter_names))
    dz = casadi.vertcat(*[xdot[export.state_names.index(name)] for name in STATE_NAMES])
    return casadi.Function("ppr_plant", [z, u, p], [dz], ["z", "u", "p"], ["dz"])


def _describe(exc: BaseException, source: str, filename: str) -> str:
    """rumoca's message; for a syntax error, its headline and the first error's place in the file.

    (rumoca's parser recovers and reports every token after the first error too, all in one
    diagnostic: only the first is the user's mistake.)
    """
    import rumoca

    message = str(exc)
    try:
        found = [d for d in rumoca.validate_source(source, model=MODEL_NAME, filename=filename) if d.level == "error"]
    except (rumoca.RumocaError, RuntimeError):
        return message
    reports = [r.strip() for d in found for r in d.message.split("\n\n\n") if r.strip()]
    if not reports:
        return message
    more = f"\n({len(reports) - 1} further syntax errors follow from this one)" if len(reports) > 1 else ""
    return f"{message.splitlines()[0]}\n{reports[0]}{more}"


def _check_names(got: list[str], want: tuple[str, ...], what: str, filename: str) -> None:
    """The model must have exactly the plant's variables (their order does not matter)."""
    if sorted(got) != sorted(want):
        raise ModelicaError(f"{MODEL_NAME} in {filename} is not the PPR plant: its {what} are "
                            f"{', '.join(got) or 'none'}, expected {', '.join(want)}")
