"""Your own DEAP algorithm on the SCTM fitness: a (mu + lambda) GA over switching sequences.

sctm_cosim's ``run_ga`` is one fixed algorithm (the paper's elitist GA).  To try another,
only the fitness is needed: ``Evaluator(scenario).evaluate(genes)`` simulates one
switching sequence through the PPRSCTM FMU and returns eq. (30) and its parts.  Everything
else here is plain DEAP.

    python examples/own_deap_script.py scenarios/case1.toml --generations 20 --population 30
"""

from __future__ import annotations

import argparse
import math
import random

import numpy as np
from deap import algorithms, base, creator, tools

from sctm_cosim.evaluation import LAWS, Evaluator
from sctm_cosim.scenario import load_scenario

# Minimise eq. (30).  The names differ from sctm_cosim.ga's creator classes on purpose.
if not hasattr(creator, "ExampleFitness"):
    creator.create("ExampleFitness", base.Fitness, weights=(-1.0,))
if not hasattr(creator, "ExampleIndividual"):
    creator.create("ExampleIndividual", list, fitness=creator.ExampleFitness)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", help="scenario TOML file, e.g. scenarios/case1.toml")
    parser.add_argument("--generations", type=int, default=20)
    parser.add_argument("--population", type=int, default=30)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)

    scenario = load_scenario(args.scenario)
    random.seed(args.seed)  # DEAP's operators draw from the global generator

    with Evaluator(scenario) as evaluator:

        def fitness(individual: list[int]) -> tuple[float]:
            result = evaluator.evaluate(np.asarray(individual, dtype=np.int8))
            # a failed simulation has total = inf (and result.error says why): the worst fitness
            return (result.total,)

        toolbox = base.Toolbox()
        toolbox.register("law", random.choice, LAWS)
        toolbox.register("individual", tools.initRepeat, creator.ExampleIndividual, toolbox.law,
                         scenario.gene_count)
        toolbox.register("population", tools.initRepeat, list, toolbox.individual)
        toolbox.register("evaluate", fitness)
        toolbox.register("mate", tools.cxTwoPoint)
        toolbox.register("mutate", tools.mutUniformInt, low=1, up=3, indpb=5.0 / scenario.gene_count)
        toolbox.register("select", tools.selBest)  # (mu + lambda): keep the mu best of both

        stats = tools.Statistics(lambda ind: ind.fitness.values[0])
        stats.register("min", np.min)
        stats.register("median", np.median)
        hall_of_fame = tools.HallOfFame(1)

        population = toolbox.population(n=args.population)
        population, logbook = algorithms.eaMuPlusLambda(
            population, toolbox, mu=args.population, lambda_=args.population, cxpb=0.5, mutpb=0.4,
            ngen=args.generations, stats=stats, halloffame=hall_of_fame, verbose=True)

        best = hall_of_fame[0]
        details = evaluator.evaluate(np.asarray(best, dtype=np.int8))
    switches = int(np.count_nonzero(np.diff(best)))
    print(f"best fitness: {best.fitness.values[0]:.6g} (tracking {details.tracking:.6g}, "
          f"penalty {details.penalty:.6g}, {switches} switches)")
    return 0 if math.isfinite(best.fitness.values[0]) else 1


if __name__ == "__main__":
    raise SystemExit(main())
