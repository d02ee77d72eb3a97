"""What a run records (sctm_cosim.ga.records): the hall of fame's fast update."""

from __future__ import annotations

import random

from sctm_cosim.scores import FAILED_FITNESS


def test_hall_of_fame_prefilter_changes_nothing():
    """``records.update_hall_of_fame`` against DEAP's own ``HallOfFame.update`` on batches with
    ties, duplicates of entries and failed (FAILED_FITNESS) candidates."""
    from deap import creator, tools

    from sctm_cosim.ga.records import update_hall_of_fame

    rng = random.Random(5)
    ours, deaps = tools.HallOfFame(10), tools.HallOfFame(10)
    for _ in range(40):
        batch = []
        for _ in range(rng.randint(0, 30)):
            ind = creator.SCTMIndividual(rng.randint(1, 3) for _ in range(6))
            ind.fitness.values = (rng.choice([FAILED_FITNESS, float(rng.randint(0, 50))]),)
            batch.append(ind)
        update_hall_of_fame(ours, batch)
        deaps.update(batch)
        assert [list(i) for i in ours] == [list(i) for i in deaps]
        assert [i.fitness.values for i in ours] == [i.fitness.values for i in deaps]
