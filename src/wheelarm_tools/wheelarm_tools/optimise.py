"""The optimiser of ``wheelarm tune``: differential evolution over a batch objective.

:func:`minimise` wraps :func:`scipy.optimize.differential_evolution` (Storn and
Price; scipy is a dependency already, and rosdistro defines a rosdep key for it but
none for a CMA-ES package). It is a plain function over a callable that scores a
whole population at once, ``objective(points (S, d)) -> (S,)``, so the caller can
spread the members over processes or a cluster, and so it can be tested on a tiny
problem with a known optimum.

The search is reproducible: the initial population is a Latin hypercube drawn from
``seed``, the start point ``x0`` replaces its first member (so the result is never
worse than the start on the same objective), and the mutation and crossover draw
from the same seeded generator. With a deterministic objective (common random
numbers: one Monte Carlo seed for every evaluation) the same call gives the same
result. ``polish`` (a local gradient search) is off: the objective is a step
function of the parameters.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["Iteration", "OptimiseResult", "minimise"]

Array = NDArray[np.float64]

#: The smallest population differential evolution can mutate (best1bin needs 4 others).
MIN_POPSIZE = 5


@dataclass(frozen=True, slots=True)
class Iteration:
    """One generation: the best point so far and its objective.

    ``iteration`` 0 is the initial population; ``evaluations`` counts all members
    scored so far; ``elapsed_s`` is wall time since the start.
    """

    iteration: int
    best_x: tuple[float, ...]
    best_objective: float
    evaluations: int
    elapsed_s: float


@dataclass(frozen=True, slots=True)
class OptimiseResult:
    """The best point found, its objective, and the history per generation."""

    x: Array
    objective: float
    history: tuple[Iteration, ...]
    evaluations: int
    message: str


def minimise(
    objective: Callable[[Array], Array],
    bounds: Sequence[tuple[float, float]],
    *,
    x0: Sequence[float] | None = None,
    iterations: int = 20,
    popsize: int = 8,
    seed: int = 0,
    on_iteration: Callable[[Iteration], None] | None = None,
) -> OptimiseResult:
    """Minimise ``objective`` over the box ``bounds`` by differential evolution.

    Parameters
    ----------
    objective : callable
        ``objective(points)`` with ``points`` of shape (S, d) returns the S values
        (lower is better); it is called once per generation.
    bounds : sequence of (lo, hi)
        The box, one pair per dimension (lo < hi).
    x0 : sequence of float, optional
        A start point inside the box; it is a member of the initial population.
    iterations : int
        Generations after the initial population (each scores ``popsize`` points).
    popsize : int
        Members of the population, >= 5.
    seed : int
        Seeds the initial population and the evolution.
    on_iteration : callable, optional
        Called with each :class:`Iteration` (the progress line).

    Returns
    -------
    OptimiseResult
        ``evaluations <= (iterations + 1) * popsize``; fewer if the population
        collapsed to one value (then ``message`` says so).
    """
    lo = np.array([b[0] for b in bounds], dtype=float)
    hi = np.array([b[1] for b in bounds], dtype=float)
    if lo.size == 0 or not np.all(lo < hi):
        raise ValueError(f"bounds {list(bounds)}: need at least one (lo, hi) with lo < hi")
    if popsize < MIN_POPSIZE:
        raise ValueError(f"popsize {popsize}: must be >= {MIN_POPSIZE}")
    if iterations < 1:
        raise ValueError(f"iterations {iterations}: must be >= 1")
    # scipy.stats and .optimize take a second to import: only where a search runs, not in
    # every start of the wheelarm command (which imports this module for MIN_POPSIZE)
    from scipy.optimize import differential_evolution
    from scipy.stats import qmc

    rng = np.random.default_rng(seed)
    unit = qmc.LatinHypercube(d=lo.size, rng=rng).random(popsize)
    init = lo + unit * (hi - lo)
    start = None if x0 is None else np.clip(np.asarray(x0, dtype=float), lo, hi)
    history: list[Iteration] = []
    best = {"x": None, "f": np.inf, "n": 0}
    t0 = time.perf_counter()

    def batch(points_t: Array) -> Array:
        # scipy's vectorised form passes (d, S); one call per generation
        points = np.atleast_2d(points_t.T)
        values = np.asarray(objective(points), dtype=float).reshape(points.shape[0])
        values = np.where(np.isfinite(values), values, np.inf)
        j = int(np.argmin(values))
        if values[j] < best["f"]:
            best.update(x=points[j].copy(), f=float(values[j]))
        best["n"] += points.shape[0]
        it = Iteration(
            len(history),
            tuple(float(v) for v in best["x"]),
            best["f"],
            best["n"],
            time.perf_counter() - t0,
        )
        history.append(it)
        if on_iteration is not None:
            on_iteration(it)
        return values

    res = differential_evolution(
        batch,
        list(zip(lo, hi, strict=True)),
        maxiter=iterations,
        init=init,
        x0=start,
        rng=rng,
        polish=False,
        tol=0.0,
        atol=0.0,
        vectorized=True,
        updating="deferred",
    )
    x = np.asarray(best["x"], dtype=float) if best["x"] is not None else np.asarray(res.x)
    return OptimiseResult(x, float(best["f"]), tuple(history), int(best["n"]), str(res.message))
