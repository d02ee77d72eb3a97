"""The run's DEAP toolbox (sctm_cosim.ga.toolbox): one generator per run, DEAP's draws."""

from __future__ import annotations

import functools
import random

import numpy as np
import pytest
from deap import tools

from sctm_cosim.ga import bind_rng, make_toolbox
from sctm_cosim.scenario import Scenario



def test_initial_population_uses_all_three_laws(small: Scenario):
    tb = make_toolbox(small.ga, small.gene_count, random.Random(3))
    pop = tb.population(n=12)
    genes = np.array(pop)
    assert genes.shape == (12, 100)
    counts = np.bincount(genes.ravel(), minlength=4)
    assert counts[0] == 0 and all(300 < c < 500 for c in counts[1:])  # about 400 each


def test_population_is_deaps_initrepeat_draw_for_draw(small: Scenario):
    """The bulk population against the plain DEAP composition it replaces."""
    from deap import creator, tools

    ours, ref = random.Random(4), random.Random(4)
    tb = make_toolbox(small.ga, small.gene_count, ours)
    gene = functools.partial(ref.choice, (1, 2, 3))
    expected = tools.initRepeat(list, functools.partial(tools.initRepeat, creator.SCTMIndividual, gene,
                                                        small.gene_count), 12)
    pop = tb.population(n=12)
    assert pop == expected and all(type(ind) is creator.SCTMIndividual for ind in pop)
    assert ours.getstate() == ref.getstate()


def test_operators_are_deap_functions_bound_to_the_run_generator():
    bound = bind_rng(tools.cxUniform, random.Random(1))
    assert bound.__code__ is tools.cxUniform.__code__
    assert bound.__globals__["random"] is not random
    with pytest.raises(RuntimeError, match="does not use the random module"):
        bind_rng(lambda x: x, random.Random(1))
