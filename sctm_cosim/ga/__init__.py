"""The genetic algorithms of the SCTM and the one loop that runs them.

``run_ga(scenario, ...)`` (``loop.py``) resolves the run's configuration (``profiles.py``),
builds the profile's ``Algorithm`` (``algorithm.py``: the paper's GA in ``elitist.py``, ours in
``sctm.py`` with its ``refinement.py``) and steps it over a back-end (``sctm_cosim.backends``),
with signals (``signals.py``) and checkpoints (``state.py``); seed schedules can replace members
of its initial population (``seeds.py``).  A candidate is ``gene_count``
law numbers; its fitness is eq. (30) (``sctm_cosim.scores``), minimised.
"""

from ..scores import FAILED_FITNESS, fitness_of, refine_objective, selection_score
from .algorithm import Algorithm, Hooks, RunConfig, Step
from .profiles import DEFAULT_PROFILE, PROFILES, GAProfile, resolve_run
from .records import HALL_OF_FAME_SIZE, LOGBOOK_HEADER
from .result import GAResult
from .signals import GAInterrupted
from .loop import AllCandidatesFailed, run_ga
from .seeds import Seed
from .toolbox import bind_rng, make_toolbox

__all__ = ["AllCandidatesFailed", "Algorithm", "DEFAULT_PROFILE", "FAILED_FITNESS", "GAInterrupted", "GAProfile", "GAResult",
           "HALL_OF_FAME_SIZE", "Hooks", "LOGBOOK_HEADER", "PROFILES", "RunConfig", "Seed", "Step", "bind_rng",
           "fitness_of", "make_toolbox", "refine_objective", "resolve_run", "run_ga", "selection_score"]
