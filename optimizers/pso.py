"""Particle swarm optimisation, vectorised over the swarm, with checkpoint and resume.

Per iteration (all particles at once)::

    v <- chi * (w v + c1 r1 (p - x) + c2 r2 (n - x)),   |v| <= v_max,   x <- x + v

with personal bests p, neighbourhood bests n (the whole swarm, or a ring), r1 and
r2 uniform in [0, 1) per particle and coordinate, and the bounds handled by
reflection (default), clipping or a random re-draw. ``inertia`` picks the
coefficients: ``"constant"`` (w fixed, chi = 1), ``"linear"`` (w falls from
``w_start`` to ``w_end`` over the budget, chi = 1) or ``"constriction"`` (Clerc and
Kennedy 2002: w = 1 and chi from phi = c1 + c2 > 4).

The swarm is an explicit, picklable :class:`SwarmState` that includes the
generator's state, so a run checkpointed at iteration j and resumed gives the
same final result, bit for bit, as an uninterrupted run.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from supportless.framework.errors import ConfigError
from supportless.framework.registry import OPTIMIZERS

from .bounds import Bounds
from .constraints import best_index, better, ranks
from .optimizer import AskTellOptimizer
from .options import build_options, choose

__all__ = [
    "ParticleSwarm",
    "PSOOptions",
    "SwarmState",
    "Inertia",
    "BoundsHandling",
    "Topology",
    "Initialization",
    "pso_step",
    "apply_bounds",
    "constriction_factor",
    "initial_positions",
    "neighbourhood_best",
    "ring_neighbours",
]


class Inertia(enum.StrEnum):
    CONSTANT = "constant"
    LINEAR = "linear"
    CONSTRICTION = "constriction"


class BoundsHandling(enum.StrEnum):
    REFLECT = "reflect"
    CLIP = "clip"
    RANDOM = "random"


class Topology(enum.StrEnum):
    GLOBAL = "global"
    RING = "ring"


class Initialization(enum.StrEnum):
    UNIFORM = "uniform"
    LHS = "lhs"


@dataclass(frozen=True)
class PSOOptions:
    """Options of :class:`ParticleSwarm` (see its docstring); validated on construction."""

    # Defaults chosen on shifted sphere / Rastrigin / Rosenbrock at k = 66 with
    # 6k and 24k evaluations (benchmarks/bench_optimizers.py, docs/bench/optimizers.md):
    # a small swarm with constant inertia and a tight velocity clamp converged
    # best within such budgets; (w, c) = (0.6, 1.7) lies inside the region
    # where the swarm converges (c1 + c2 < 24 (1 - w^2) / (7 - 5 w), Poli 2009).
    swarm_size: int = 30
    inertia: Inertia = Inertia.CONSTANT
    w: float = 0.6
    w_start: float = 0.9
    w_end: float = 0.4
    c1: float = 1.7
    c2: float = 1.7
    velocity_clamp: float | None = 0.1
    initial_velocity: float = 0.0
    bounds: BoundsHandling = BoundsHandling.REFLECT
    topology: Topology = Topology.GLOBAL
    ring_radius: int = 1
    init: Initialization = Initialization.LHS
    include_rest_pose: bool = True

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "inertia", choose(Inertia, self.inertia, "inertia"))
        set_(self, "bounds", choose(BoundsHandling, self.bounds, "bounds"))
        set_(self, "topology", choose(Topology, self.topology, "topology"))
        set_(self, "init", choose(Initialization, self.init, "init"))
        if isinstance(self.swarm_size, bool) or not isinstance(self.swarm_size, (int, np.integer)) or self.swarm_size < 2:
            raise ConfigError(f"swarm_size must be an integer >= 2, got {self.swarm_size!r}", "set swarm_size >= 2")
        for name in ("w", "w_start", "w_end", "c1", "c2", "initial_velocity"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value) or value < 0:
                raise ConfigError(f"{name} must be a finite number >= 0, got {value!r}", f"set {name} >= 0")
        if self.velocity_clamp is not None and not (
            isinstance(self.velocity_clamp, (int, float)) and self.velocity_clamp > 0
        ):
            raise ConfigError(
                f"velocity_clamp must be > 0 (a fraction of the range) or null, got {self.velocity_clamp!r}",
                "set velocity_clamp to e.g. 0.2, or null for no clamp",
            )
        if isinstance(self.ring_radius, bool) or not isinstance(self.ring_radius, (int, np.integer)) or self.ring_radius < 1:
            raise ConfigError(f"ring_radius must be an integer >= 1, got {self.ring_radius!r}", "set ring_radius >= 1")
        if self.inertia is Inertia.CONSTRICTION and self.c1 + self.c2 <= 4:
            raise ConfigError(
                f"constriction needs c1 + c2 > 4, got {self.c1 + self.c2:g}",
                "set c1 = c2 = 2.05 (the usual choice) or use inertia 'constant'",
            )


class SwarmState(NamedTuple):
    """The whole swarm, as a picklable value.

    Attributes
    ----------
    positions : (P, k) array
        Points to be evaluated next.
    velocities : (P, k) array
        The velocities that moved the particles to ``positions``.
    best_positions : (P, k) array
        Each particle's best point so far (personal best).
    best_values : (P,) array
        Objective at ``best_positions`` (+inf before the first evaluation).
    iteration : int
        Swarm updates done.
    rng_state : dict
        ``numpy.random.PCG64().state`` of the generator the next update draws from.
    best_violations : (P,) array or None
        Total constraint violation at ``best_positions`` (None for an
        unconstrained objective): personal bests are feasible-first.
    """

    positions: np.ndarray
    velocities: np.ndarray
    best_positions: np.ndarray
    best_values: np.ndarray
    iteration: int
    rng_state: dict
    best_violations: np.ndarray | None = None


# --------------------------------------------------------------------------- pure parts


def constriction_factor(c1: float, c2: float) -> float:
    """Clerc-Kennedy chi = 2 / |2 - phi - sqrt(phi^2 - 4 phi)| with phi = c1 + c2 > 4 (0.7298 at 4.1)."""
    phi = c1 + c2
    return 2.0 / abs(2.0 - phi - math.sqrt(phi * phi - 4.0 * phi))


def pso_step(
    X: np.ndarray,
    V: np.ndarray,
    P_best: np.ndarray,
    N_best: np.ndarray,
    r1: np.ndarray,
    r2: np.ndarray,
    *,
    w: float,
    c1: float,
    c2: float,
    chi: float = 1.0,
    v_max: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One velocity and position update, with the random draws given (a pure function).

    Parameters
    ----------
    X, V : (P, k) arrays
        Positions and velocities.
    P_best : (P, k) array
        Personal bests.
    N_best : (P, k) or (1, k) array
        Neighbourhood bests (one row for the global-best topology).
    r1, r2 : (P, k) arrays
        Uniform draws in [0, 1).
    w, c1, c2, chi : float
        Inertia, cognitive and social weights, constriction factor.
    v_max : (k,) array, optional
        Componentwise velocity limit.

    Returns
    -------
    X_new, V_new : (P, k) arrays
        ``V_new = clip(chi (w V + c1 r1 (P_best - X) + c2 r2 (N_best - X)), -v_max, v_max)``,
        ``X_new = X + V_new`` (bounds are not applied here; see :func:`apply_bounds`).
    """
    # In-place arithmetic on fresh temporaries: about half the allocations of the
    # plain expression, which matters at P = 200, k = 66 (the overhead goal is 1 ms).
    cognitive = np.subtract(P_best, X)
    cognitive *= r1
    social = np.subtract(N_best, X)
    social *= r2
    V_new = V * (chi * w)
    cognitive *= chi * c1
    social *= chi * c2
    V_new += cognitive
    V_new += social
    if v_max is not None:
        np.clip(V_new, -v_max, v_max, out=V_new)
    return X + V_new, V_new


def apply_bounds(
    X: np.ndarray,
    V: np.ndarray,
    bounds: Bounds,
    strategy: BoundsHandling | str,
    rng: np.random.Generator | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Bring positions back into the box and adjust the velocities of the coordinates moved.

    Parameters
    ----------
    X, V : (P, k) arrays
        Positions after a step (possibly outside) and their velocities.
    bounds : Bounds
    strategy : ``"reflect"``, ``"clip"`` or ``"random"``
        reflect: mirror at the violated bound (repeatedly, for any overshoot), and
        reverse the velocity component; clip: project onto the bound and zero the
        velocity component; random: draw the coordinate uniformly in its range and
        zero the velocity component.
    rng : numpy.random.Generator
        Needed by ``"random"`` only; it draws one (P, k) array, whether or not
        any coordinate is outside, so the draw sequence does not depend on the data.

    Returns
    -------
    X_new, V_new : (P, k) arrays inside the box (new arrays; inputs are not modified).
    """
    strategy = choose(BoundsHandling, strategy, "bounds")
    lower, upper = bounds.lower, bounds.upper
    # Written so that NaN and infinite coordinates (a diverging swarm) count as outside.
    outside = ~((X >= lower) & (X <= upper))
    fresh = None
    if strategy is BoundsHandling.RANDOM:
        if rng is None:
            raise ValueError("bounds handling 'random' needs a generator")
        fresh = rng.random(X.shape)
    rows, cols = np.nonzero(outside)
    if rows.size == 0:
        return X, V
    # Work on the violating coordinates only: usually a small fraction of P x k.
    lo, hi, x = lower[cols], upper[cols], X[rows, cols]
    X_new, V_new = X.copy(), V.copy()
    if strategy is BoundsHandling.RANDOM:
        X_new[rows, cols] = lo + fresh[rows, cols] * (hi - lo)
        V_new[rows, cols] = 0.0
    elif strategy is BoundsHandling.CLIP:
        X_new[rows, cols] = np.clip(x, lo, hi)
        V_new[rows, cols] = 0.0
    else:
        # Reflection as a triangle wave of period 2 * width: exact for any overshoot.
        width = hi - lo
        safe_width = np.where(width > 0, width, 1.0)
        with np.errstate(invalid="ignore"):  # inf and NaN coordinates are replaced below
            phase = np.mod(x - lo, 2.0 * safe_width)
        reflected = np.where(width > 0, lo + safe_width - np.abs(phase - safe_width), lo)
        # Roundoff in mod can land a hair outside; the box is a hard guarantee.
        X_new[rows, cols] = np.clip(reflected, lo, hi)
        V_new[rows, cols] = -V[rows, cols]
    lost = ~np.isfinite(x)
    if strategy is not BoundsHandling.RANDOM and lost.any():
        # No reflection or clip of inf or NaN is a point: the nearer bound for
        # +-inf, the middle for NaN, at rest.
        r, c, v = rows[lost], cols[lost], x[lost]
        X_new[r, c] = np.where(v > 0, upper[c], np.where(v < 0, lower[c], 0.5 * (lower[c] + upper[c])))
        V_new[r, c] = 0.0
    return X_new, V_new


def initial_positions(
    bounds: Bounds, count: int, method: Initialization | str, rng: np.random.Generator
) -> np.ndarray:
    """(count, k) points in the box: uniform, or a Latin hypercube (one point per stratum per axis)."""
    method = choose(Initialization, method, "init")
    k = bounds.dim
    if method is Initialization.UNIFORM:
        unit = rng.random((count, k))
    else:
        strata = rng.permuted(np.tile(np.arange(count), (k, 1)), axis=1).T
        unit = (strata + rng.random((count, k))) / count
    return bounds.lower + unit * bounds.width


def ring_neighbours(count: int, ring_radius: int) -> np.ndarray:
    """(P, 2r + 1) int array: row i lists particles i - r .. i + r (modulo P)."""
    offsets = np.arange(-ring_radius, ring_radius + 1)
    return (np.arange(count)[:, None] + offsets[None, :]) % count


def neighbourhood_best(
    best_positions: np.ndarray,
    best_values: np.ndarray,
    topology: Topology,
    ring_radius: int = 1,
    neighbours: np.ndarray | None = None,
    best_violations: np.ndarray | None = None,
) -> np.ndarray:
    """Best personal best each particle sees: (1, k) for the global topology, (P, k) for a ring.

    On a ring, particle i sees particles i - r .. i + r (indices modulo P);
    ``neighbours`` is :func:`ring_neighbours` precomputed (optional). With
    ``best_violations`` "best" follows the feasibility rules (:mod:`.constraints`).
    """
    if topology is Topology.GLOBAL:
        if best_violations is None:
            return best_positions[int(np.argmin(best_values))][None, :]
        return best_positions[best_index(best_values, best_violations)][None, :]
    count = best_values.shape[0]
    if neighbours is None:
        neighbours = ring_neighbours(count, ring_radius)
    key = best_values if best_violations is None else ranks(best_values, best_violations)
    winner = neighbours[np.arange(count), np.argmin(key[neighbours], axis=1)]
    return best_positions[winner]


# --------------------------------------------------------------------------- optimizer


@OPTIMIZERS.register("pso", batched=True, supports_resume=True, is_global=True)
class ParticleSwarm(AskTellOptimizer):
    """Particle swarm optimisation (registered as ``"pso"``).

    All options are keyword-only; :class:`PSOOptions` holds the defaults.

    Parameters
    ----------
    swarm_size : int
        Particles P (>= 2). The default 30 suits budgets of 5k-25k evaluations in
        20-70 dimensions (docs/bench/optimizers.md); the original paper used 200.
    inertia : ``"constant"``, ``"linear"`` or ``"constriction"``
        Coefficient scheme (module docstring).
    w : float
        Inertia weight for ``"constant"``.
    w_start, w_end : float
        Inertia weight at the start and the end of the budget for ``"linear"``.
    c1, c2 : float
        Cognitive (personal best) and social (neighbourhood best) weights.
    velocity_clamp : float or None
        Largest velocity component as a fraction of the range of its coordinate.
    initial_velocity : float
        Initial velocities uniform in +-initial_velocity x range.
    bounds : ``"reflect"``, ``"clip"`` or ``"random"``
        Bounds handling (:func:`apply_bounds`).
    topology : ``"global"`` or ``"ring"``
        Who informs whom; ``ring_radius`` neighbours on each side for a ring.
    init : ``"lhs"`` or ``"uniform"``
        Initial positions: Latin hypercube or uniform.
    include_rest_pose : bool
        Make particle 0 the rest pose x = 0 (clipped into the box).
    """

    registry_name = "pso"
    batched = True
    supports_resume = True
    is_global = True
    deterministic = False
    # Feasibility rules (Deb 2000) for personal and neighbourhood bests.
    handles_constraints = True

    def __init__(self, **options: Any):
        self.options: PSOOptions = build_options(PSOOptions, self.registry_name, options)
        o = self.options
        self._chi = constriction_factor(o.c1, o.c2) if o.inertia is Inertia.CONSTRICTION else 1.0
        # One bit generator reused across tells (the state it draws from always
        # comes from the SwarmState): loading a state is cheaper than building
        # and seeding a generator every iteration. So one instance must not run
        # two minimisations at the same time in different threads.
        self._bit_generator = np.random.PCG64(0)
        self._generator = np.random.Generator(self._bit_generator)
        self._ring: np.ndarray | None = None  # ring_neighbours, built on first use

    def inertia_weight(self, progress: float) -> float:
        """w for the fraction ``progress`` in [0, 1] of the budget used."""
        o = self.options
        if o.inertia is Inertia.LINEAR:
            return o.w_start + (o.w_end - o.w_start) * progress
        if o.inertia is Inertia.CONSTRICTION:
            return 1.0
        return o.w

    def _rng(self, rng_state: dict) -> np.random.Generator:
        self._bit_generator.state = rng_state
        return self._generator

    def init_state(self, bounds: Bounds, seed: int) -> SwarmState:
        """The initial swarm: LHS/uniform positions (particle 0 at rest), velocities, no bests yet."""
        o = self.options
        rng = np.random.Generator(np.random.PCG64(seed))
        positions = initial_positions(bounds, o.swarm_size, o.init, rng)
        if o.include_rest_pose:
            positions[0] = bounds.rest_point()
        velocities = (rng.random(positions.shape) * 2.0 - 1.0) * (o.initial_velocity * bounds.width)
        return SwarmState(
            positions=positions,
            velocities=velocities,
            best_positions=positions.copy(),
            best_values=np.full(o.swarm_size, np.inf),
            iteration=0,
            rng_state=rng.bit_generator.state,
        )

    def ask(self, state: SwarmState) -> np.ndarray:
        return state.positions

    def tell(
        self, state: SwarmState, values: np.ndarray, bounds: Bounds, progress: float, violations: np.ndarray | None = None
    ) -> SwarmState:
        """Update personal bests with ``values`` (P,) of ``state.positions`` (and their
        total constraint ``violations``, feasible first), then move the swarm."""
        o = self.options
        X = state.positions
        best_violations = state.best_violations
        if violations is None:
            improved = values < state.best_values
        else:
            if best_violations is None:
                best_violations = np.full(values.shape, np.inf)
            improved = better(values, violations, state.best_values, best_violations)
        if improved.any():
            best_values = state.best_values.copy()
            best_values[improved] = values[improved]
            best_positions = state.best_positions.copy()
            best_positions[improved] = X[improved]
            if violations is not None:
                best_violations = best_violations.copy()
                best_violations[improved] = violations[improved]
        else:  # states are never modified in place, so sharing the arrays is safe
            best_values, best_positions = state.best_values, state.best_positions
        if o.topology is Topology.RING and (self._ring is None or self._ring.shape[0] != X.shape[0]):
            self._ring = ring_neighbours(X.shape[0], o.ring_radius)
        neighbours = neighbourhood_best(best_positions, best_values, o.topology, o.ring_radius, self._ring, best_violations)
        rng = self._rng(state.rng_state)
        r1, r2 = rng.random((2,) + X.shape)
        v_max = None if o.velocity_clamp is None else o.velocity_clamp * bounds.width
        X_new, V_new = pso_step(
            X,
            state.velocities,
            best_positions,
            neighbours,
            r1,
            r2,
            w=self.inertia_weight(progress),
            c1=o.c1,
            c2=o.c2,
            chi=self._chi,
            v_max=v_max,
        )
        X_new, V_new = apply_bounds(X_new, V_new, bounds, o.bounds, rng)
        return SwarmState(
            positions=X_new,
            velocities=V_new,
            best_positions=best_positions,
            best_values=best_values,
            iteration=state.iteration + 1,
            rng_state=rng.bit_generator.state,
            best_violations=best_violations,
        )
