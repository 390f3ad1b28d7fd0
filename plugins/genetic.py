"""`genetic`: the genetic-algorithm baseline of section 3.4.

An individual is a gene g in [0, 1)^n_max read module by module: element j picks among the modules valid after the
first j (`Arrangement.valid_next()`, in catalogue order) the one at floor(g_j * count). Decoding stops at an
end-effector; a gene that gets to the last slot is finished there, since only end-effectors are valid in it.

Fitness is a penalty (lower is better): the robot's cost w_J N_J + w_M M plus, for every target not reached,
`error_weight` * (1 + min(error_cap, position_error / eps_p + axis_error / eps_n [+ torque overload])), or just
`error_weight` per target with `fitness=reached`. A target the torque evaluator rejects is unreached like any other;
its pose error is small, so its relative overload is added to tell a nearly strong enough arm from a hopeless one.
An incomplete gene (a catalogue whose rules dead-end) scores worse than every complete robot.

Each generation keeps the `elite` fraction unchanged and breeds the rest from it: two elite parents, crossover with
probability `crossover_rate`, then each gene element resampled with probability `mutation_rate`.
"""
from __future__ import annotations

import numpy as np

from modsyn.arrangement import Arrangement
from modsyn.chain import Chain, torque_overload
from modsyn.hookspecs import hookimpl
from modsyn.interfaces import Configurable, Option, between, one_of

CROSSOVERS = ("uniform", "one-point")
FITNESS = ("error", "reached")


class Genetic(Configurable):
    name = "genetic"
    description = "genetic algorithm over genes in [0,1)^n_max decoded into valid modules (paper 3.4)"
    options = {
        "population": Option(30, int, "individuals per generation", between(2, 100_000)),
        "elite": Option(0.2, float, "fraction of each generation kept unchanged and used as parents",
                        lambda v: None if 0 < v < 1 else "must be within (0, 1)"),
        "crossover": Option("uniform", str, "crossover of two parents' genes: uniform | one-point",
                            one_of(*CROSSOVERS)),
        "crossover_rate": Option(0.9, float, "probability that a child is a crossover of two parents (else a copy of "
                                             "one)", between(0.0, 1.0)),
        "mutation_rate": Option(0.1, float, "probability that each gene element is resampled", between(0.0, 1.0)),
        "generations": Option(None, int, "generations to run, the random first one included (None: until the "
                                         "budget)", between(1, 10_000_000)),
        "fitness": Option("error", str, "target term: error (capped normalised IK error of unreached targets) | "
                                        "reached", one_of(*FITNESS)),
        "error_cap": Option(10.0, float, "cap on one unreached target's normalised IK error", between(0.0, 1e6)),
        "error_weight": Option(1.0, float, "penalty per unit of target error, in cost units", between(0.0, 1e6)),
        "patience": Option(100, int, "stop after this many generations in a row that evaluate no new robot",
                           between(1, 10_000_000)),
    }

    def __init__(self, registry=None, *, population, elite, crossover, crossover_rate, mutation_rate, generations,
                 fitness, error_cap, error_weight, patience):
        # the values arrive typed, checked and defaulted by the option table (Configurable)
        self.population, self.elite, self.crossover = population, elite, crossover
        self.crossover_rate, self.mutation_rate, self.generations = crossover_rate, mutation_rate, generations
        self.fitness, self.error_cap, self.error_weight, self.patience = fitness, error_cap, error_weight, patience
        self.generation = 0

    # -- genes -----------------------------------------------------------------------------------------------------
    @staticmethod
    def decode(module_set, gene) -> Arrangement:
        a = Arrangement(module_set)
        for g in gene:
            choices = np.flatnonzero(a.valid_next())
            if not len(choices):
                break
            a = a.append(choices[min(int(g * len(choices)), len(choices) - 1)])
            if a.complete:
                break
        return a

    def _breed(self, rng, elites: np.ndarray, n: int) -> np.ndarray:
        k, length = elites.shape
        children = np.empty((n, length))
        for c in range(n):
            a, b = rng.integers(k, size=2)
            child = elites[a].copy()
            if rng.random() < self.crossover_rate:
                if self.crossover == "uniform":
                    take = rng.random(length) < 0.5
                else:
                    take = np.arange(length) >= rng.integers(1, length) if length > 1 else np.zeros(1, bool)
                child[take] = elites[b][take]
            mutate = rng.random(length) < self.mutation_rate
            child[mutate] = rng.random(int(mutate.sum()))
            children[c] = child
        return children

    # -- fitness ---------------------------------------------------------------------------------------------------
    def penalty(self, evaluation, task, torque_margin: float = 1.0) -> float:
        total = 0.0
        peak = None
        for t in evaluation.targets:
            if t.reached:
                continue
            if self.fitness == "reached":
                total += 1.0
                continue
            err = t.position_error / task.eps_p + t.axis_error / task.eps_n
            if t.failure == "torque" and t.torques is not None:
                if peak is None:
                    peak = Chain.of(evaluation.arrangement).peak_torque
                err += torque_overload(t.torques, peak, torque_margin)
            total += 1.0 + min(self.error_cap, err)
        return evaluation.cost + self.error_weight * total

    def _incomplete_penalty(self, arrangement, task) -> float:
        worst = len(task.targets) * (1.0 + (self.error_cap if self.fitness == "error" else 0.0))
        return task.cost(arrangement) + self.error_weight * worst + 1.0

    # -- search ----------------------------------------------------------------------------------------------------
    def run(self, ctx):
        ms, task, rng = ctx.module_set, ctx.task, ctx.rng
        margin = ctx.evaluator.torque_margin
        P = self.population
        n_elite = min(P - 1, max(1, int(round(self.elite * P))))
        scores: dict[Arrangement, float] = {}
        genes = rng.random((P, ms.n_max))
        self.generation, stale = 0, 0
        while True:
            fitness = np.empty(P)
            robots = []
            new = 0
            for k in range(P):
                a = self.decode(ms, genes[k])
                robots.append(a)
                if not a.complete:
                    fitness[k] = self._incomplete_penalty(a, task)
                    yield None
                    continue
                if a not in ctx.cache:
                    new += 1
                ev = ctx.evaluate(a)
                if a not in scores:
                    scores[a] = self.penalty(ev, task, margin)
                fitness[k] = scores[a]
                # after every individual, evaluated or cached: a population of known robots must still let the
                # driver stop on time
                yield ev
            self.generation += 1
            if self.generations is not None and self.generation >= self.generations:
                return
            stale = 0 if new else stale + 1
            if self.patience is not None and stale >= self.patience:
                return
            order = np.argsort(fitness, kind="stable")
            # many genes decode to one robot; elites of distinct robots keep the parents from collapsing onto the
            # best one (copies only fill in when the population holds too few distinct robots)
            first, seen = [], set()
            for k in order:
                if robots[k] not in seen:
                    seen.add(robots[k])
                    first.append(k)
            taken = set(first)
            chosen = (first + [k for k in order if k not in taken])[:n_elite]
            elites = genes[chosen]
            genes = np.vstack([elites, self._breed(rng, elites, P - n_elite)])


@hookimpl
def modsyn_searchers():
    return [Genetic]
