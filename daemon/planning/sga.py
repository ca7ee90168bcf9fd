"""The simple genetic algorithm (paper, section 3.2 and 3.4) on tours, with local search.

Structure as published: a population seeded with nearest neighbour and random tours; each
generation a mating pool drawn by roulette wheel; pairs crossed with probability Pc; every
gene mutated with probability Pm; the fittest submitted. As the paper's "SGA based on
Lin-Kernighan tour" implies, every tour (seeds and offspring) is then improved by 2-opt and
Or-opt (see ``local_search``), starting only from the nodes whose edges differ from the first
parent. The operators that keep tours valid and how they map to the paper's are described in
``operators``.

Anytime: a ``should_stop`` callback (deadline or cancel) is polled before every offspring and
inside the local search; the best tour found so far is always a valid answer.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from typing import Literal

import numpy as np

from pathguard.planning import operators
from pathguard.planning.construct import nn_order
from pathguard.planning.local_search import LocalSearch
from pathguard.planning.problem import Problem, exact_optimum

DUPLICATE_M = 1e-6  # tours whose lengths differ by less are taken to be the same tour


@dataclass(frozen=True)
class SgaParams:
    """SGA parameters; see PRESETS."""

    population: int = 10
    generations: int | None = 10  # None: until the deadline, a cancel or ``stall_generations``
    crossover_p: float = 0.8
    mutation_p: float = 0.01  # per gene for "swap", per child for "segment_swap"
    crossover: Literal["ox1", "erx"] = "ox1"
    mutation: Literal["swap", "segment_swap"] = "swap"
    # "generational": children replace the population (as published); "elitist": the best
    # distinct tours of parents and children survive.
    survivors: Literal["generational", "elitist"] = "generational"
    stall_generations: int | None = None  # stop after this many generations without a better tour
    local_search: bool = True
    neighbours: int = 10  # neighbour-list length of the local search

    def __post_init__(self) -> None:
        if self.population < 2:
            raise ValueError(f"SGA population must be at least 2, found {self.population}")
        if self.generations is not None and self.generations < 1:
            raise ValueError(f"SGA generations must be at least 1, found {self.generations}")
        for name in ("crossover_p", "mutation_p"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"SGA {name} must be in [0, 1], found {value}")


# As published: population 10, 10 generations, roulette wheel, Pc 0.8, Pm 0.01.
PAPER = SgaParams()
# Tuned for tour quality per millisecond (pathguard bench plan).
DEFAULT = SgaParams(population=8, generations=None, crossover_p=0.5, mutation_p=0.9, crossover="erx",
                    mutation="segment_swap", survivors="elitist", stall_generations=60)
PRESETS: dict[str, SgaParams] = {"paper": PAPER, "default": DEFAULT}


def sga_params_from_config(planner_cfg: object) -> SgaParams:
    """The preset named by a ``[planner]`` config section with its overrides applied."""
    preset = getattr(planner_cfg, "preset", "default")
    if preset not in PRESETS:
        raise ValueError(f"unknown SGA preset {preset!r}, expected one of {sorted(PRESETS)}")
    names = {f.name for f in fields(SgaParams)}
    overrides = {k: getattr(planner_cfg, k) for k in ("population", "generations", "crossover_p", "mutation_p")
                 if k in names and getattr(planner_cfg, k, None) is not None}
    return replace(PRESETS[preset], **overrides)


@dataclass(frozen=True)
class SgaResult:
    tour: list[int]  # closed-form tour of the problem, fixed prefix first
    cost: float
    seed_cost: float  # the nearest-neighbour seed after local search
    initial_cost: float  # the best tour of the initial population (seed and random tours, local-searched)
    generations: int
    offspring: int


def _canonical(problem: Problem, tour: list[int]) -> list[int]:
    i = tour.index(problem.start)
    t = tour[i:] + tour[:i]
    if not problem.closed and t[1] != problem.n:
        t = [t[0], *reversed(t[1:])]
    return t


def _changed_nodes(child: list[int], parent: list[int]) -> list[int]:
    """Endpoints of the child's edges that the parent does not have."""
    m = len(parent)
    succ = [0] * m
    pred = [0] * m
    prev = parent[-1]
    for v in parent:
        succ[prev] = v
        pred[v] = prev
        prev = v
    out: list[int] = []
    prev = child[-1]
    for v in child:
        if succ[prev] != v and pred[prev] != v:
            out.append(prev)
            out.append(v)
        prev = v
    return out


def run_sga(problem: Problem, params: SgaParams, rng: np.random.Generator,
            should_stop: Callable[[], bool], ls: LocalSearch | None = None, *,
            restart_on_stall: bool = False) -> SgaResult:
    """Evolve tours of ``problem`` until the generations are done or ``should_stop()``.

    ``restart_on_stall`` (given a deadline): a stalled population keeps its best tour and is
    refilled with fresh random tours instead of ending the run, so the time given is used.
    """
    ls = ls or LocalSearch(problem.cost, params.neighbours)
    n_fixed = len(problem.fixed)
    cost = problem.tour_cost

    def improve(tour: list[int], dirty: list[int] | None) -> list[int]:
        if not params.local_search:
            return tour
        better, _ = ls.improve(tour, dirty, should_stop)
        return _canonical(problem, better)

    seed_path = nn_order(problem.cost[:problem.n, :problem.n], problem.start, problem.end)
    seed = improve(problem.canonical(seed_path), None)
    seed_cost = cost(seed)
    pop, lengths = [seed], [seed_cost]
    free = problem.free

    def fill() -> None:
        while len(pop) < params.population and not should_stop():
            body = list(free)
            rng.shuffle(body)
            tour = improve(problem.fixed + body, None)
            pop.append(tour)
            lengths.append(cost(tour))

    fill()
    best_i = int(np.argmin(lengths))
    best, best_cost = pop[best_i], lengths[best_i]
    initial_cost = best_cost
    # A small problem's optimum is known at once: reached, no deadline's time can better it.
    optimum = exact_optimum(problem)
    optimal = (lambda: False) if optimum is None else (lambda: best_cost <= optimum + DUPLICATE_M)

    # A small tour has few places left to improve: give up sooner (n = 12 is solved in a few generations).
    stall_limit = None if params.stall_generations is None else min(params.stall_generations, max(10, len(free)))
    generation = offspring = stall = 0
    while (params.generations is None or generation < params.generations) and not should_stop() and not optimal():
        mates = operators.roulette(lengths, len(pop), rng)
        children: list[list[int]] = []
        child_lengths: list[float] = []
        for k in range(len(mates)):
            if should_stop():
                break
            p1 = pop[mates[k]]
            p2 = pop[mates[int(rng.integers(len(mates)))]]
            if rng.random() < params.crossover_p and p2 is not p1:
                if params.crossover == "erx":
                    child = operators.erx(p1, p2, n_fixed, ls.near, rng)
                else:
                    child = operators.ox1(p1, p2, n_fixed, rng)
            else:
                child = list(p1)
            if params.mutation == "swap":
                child = operators.swap_mutation(child, n_fixed, params.mutation_p, rng)
            elif rng.random() < params.mutation_p:
                child = operators.segment_swap(child, n_fixed, rng)
            child = improve(child, _changed_nodes(child, p1))
            children.append(child)
            child_lengths.append(cost(child))
            offspring += 1
        if not children:
            break
        pop, lengths = _survivors(params, pop, lengths, children, child_lengths)
        generation += 1
        i = int(np.argmin(child_lengths))
        if child_lengths[i] < best_cost - DUPLICATE_M:
            best, best_cost, stall = children[i], child_lengths[i], 0
        else:
            stall += 1
            if stall_limit is not None and stall >= stall_limit:
                if not restart_on_stall:
                    break
                pop, lengths, stall = [best], [best_cost], 0
                fill()
    return SgaResult(best, best_cost, seed_cost, initial_cost, generation, offspring)


def _survivors(params: SgaParams, pop: list[list[int]], lengths: list[float], children: list[list[int]],
               child_lengths: list[float]) -> tuple[list[list[int]], list[float]]:
    size = len(pop)
    if params.survivors == "generational":
        if len(children) >= size:
            return children[:size], child_lengths[:size]
        # cut short by the deadline: the best parents fill the places left
        keep = np.argsort(lengths)[: size - len(children)].tolist()
        return children + [pop[i] for i in keep], child_lengths + [lengths[i] for i in keep]
    everyone = pop + children
    all_lengths = lengths + child_lengths
    order = np.argsort(all_lengths, kind="stable").tolist()
    kept: list[int] = []
    extra: list[int] = []
    for i in order:
        if kept and abs(all_lengths[i] - all_lengths[kept[-1]]) < DUPLICATE_M:
            extra.append(i)  # a copy: kept only if there are too few distinct tours
        else:
            kept.append(i)
        if len(kept) == size:
            break
    kept += extra[: size - len(kept)]
    return [everyone[i] for i in kept], [all_lengths[i] for i in kept]


def deadline_stop(deadline_s: float | None, cancel: Callable[[], bool] | None) -> Callable[[], bool]:
    """A ``should_stop`` that is true once ``deadline_s`` has passed or ``cancel()`` says so."""
    end = None if deadline_s is None else time.perf_counter() + deadline_s
    if end is None and cancel is None:
        return lambda: False
    if end is None:
        return cancel  # type: ignore[return-value]
    if cancel is None:
        return lambda: time.perf_counter() >= end
    return lambda: time.perf_counter() >= end or bool(cancel())
