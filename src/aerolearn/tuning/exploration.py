"""Active exploration of NMPC weight sets (thesis Algorithm 1), its SQLite store, and baselines.

Search space (6.4): every weight is an integer ``n`` in ``[10, 99]`` explored first, then scaled
by 1, 1, 1, 0.1, 0.1, 0.1 (``W_x``: position, velocity) and 1, 1, 1, 1e-3 (``W_u``: attitude,
thrust). (6.4) states only orders of magnitude, ``W_x = diag(O(10^2) x 3, O(10^1) x 3)``,
``W_u = diag(O(10^2) x 3, O(10^-2))``, read here as bounds (position < 10^2, velocity < 10^1,
attitude < 10^2) and the thrust's order (10^-2). The scaling is fixed by the thesis's own tuned
sets, which the search produced: ``W_x = diag(16, 11, 13, 2.0, 2.1, 2.3)``,
``W_u = diag(17, 13, 76, 0.058)`` (§6.6.1) and ``diag(17, 11, 14, 1.5, 1.8, 1.9)``,
``diag(20, 15, 68, 0.064)`` (§6.6.2) are two-digit integers times exactly these scales (as are
the trial-and-error weights (3.6)). Scaling 10, 10, 10, 1, 1, 1, 10, 10, 10, 1e-3 instead (the
orders of (6.4) read literally) leaves both tuned sets outside the space even up to a common
factor: their thrust weight relative to the position weights would be 10x too large for it.

Each episode draws ``eps* ~ U[0, 1]``: if ``eps* < eps`` (or the lookup table is still empty) a
random set is drawn, else a set within ``lambda`` (a fraction of each weight's magnitude) of the
best set of the table (6.7). So ``eps = 1`` is the thesis's random search and ``eps = 0`` its
fine-tuning. (The listing of Algorithm 1 has the two branches the other way round; the thesis's
text, "eps = 1 random" and "eps = 0: no trial with a random weight set", fixes the meaning used
here.) With the x/y-symmetry heuristic the y weights (position, velocity, pitch) are drawn within
±10 % of the x ones. Positive sets enter the lookup table; ``N_w`` (its size) decays the
tolerances (6.8).

Every episode is committed to SQLite as it finishes; its random draws come from a generator seeded
by ``(seed, episode)``, so a session resumed after an interruption continues exactly as an
uninterrupted one would.
"""

from __future__ import annotations

import enum
import json
import math
import sqlite3
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from aerolearn.config import require, require_int, require_vector
from aerolearn.parallel import derive_seed

#: scale of each integer in [10, 99] (see the module docstring: the thesis's tuned sets)
SCALES: tuple[float, ...] = (1.0, 1.0, 1.0, 0.1, 0.1, 0.1, 1.0, 1.0, 1.0, 1e-3)
#: (x index, y index) pairs of the symmetry heuristic
SYMMETRIC_PAIRS: tuple[tuple[int, int], ...] = ((0, 1), (3, 4), (6, 7))
INT_LOW, INT_HIGH = 10, 99
#: the mass of the vehicle the default space was fixed on (``quad-micro``, thesis §6.2), kg
REFERENCE_MASS_KG = 0.89


@dataclass(frozen=True)
class SearchSpace:
    """The search space (6.4): integers ``[int_low, int_high]``, each times its scale.

    Algorithm 1 starts by specifying these bounds; the default is the micro quadrotor's (module
    docstring). Another vehicle may need other scales: the thrust weight ``W_u[3]`` weighs
    ``(F_z - 1.2 m g)^2`` in N^2, so a heavier vehicle wants a smaller one for the same balance.

    Attributes
    ----------
    int_low, int_high : the integers' range (inclusive, ``1 <= int_low < int_high``)
    scales : (10,) factor of each integer: ``[W_x (x, y, z, u, v, w), W_u (phi, theta, psi, F_z)]``
        (the weights' units, :class:`~aerolearn.tuning.nmpc.WeightSet`)
    """

    int_low: int = INT_LOW
    int_high: int = INT_HIGH
    scales: tuple[float, ...] = SCALES

    def __post_init__(self) -> None:
        require_int(self.int_low, "space.int_low", 1)
        require_int(self.int_high, "space.int_high", self.int_low + 1)
        require_vector(self.scales, 10, "space.scales")
        require(all(v > 0 for v in self.scales), "space.scales", "must all be positive")

    def weights(self, ints: np.ndarray) -> np.ndarray:
        """Scaled weights (10,) of integers (10,)."""
        return np.asarray(ints, float) * np.asarray(self.scales, float)

    def clip(self, ints: np.ndarray) -> np.ndarray:
        """``ints`` clipped into ``[int_low, int_high]``."""
        return np.clip(ints, self.int_low, self.int_high)

    def for_mass(self, mass_kg: float) -> SearchSpace:
        """This space for a vehicle of ``mass_kg`` (kg): the thrust weight's scale times
        ``(m_ref / mass)^2``, ``m_ref`` = :data:`REFERENCE_MASS_KG`.

        The thrust term of the cost is ``W_u[3] (F_z - 1.2 m g)^2`` with ``F_z`` in N, so for the
        same accelerations it grows with the mass squared; this keeps its balance against the
        position, velocity and attitude terms (whose units do not depend on the mass) as in the
        micro quadrotor's space. The other scales are unchanged.
        """
        require(mass_kg > 0, "mass", "must be positive (kg)")
        k = (REFERENCE_MASS_KG / float(mass_kg)) ** 2
        return SearchSpace(self.int_low, self.int_high, (*self.scales[:9], self.scales[9] * k))

    def stored(self) -> dict[str, Any]:
        """The entries a session's stored configuration gets for this space: none for the shipped
        space (so stores written before it was configurable still match), else ``{"space": ...}``."""
        return {} if self == SearchSpace() else {"space": asdict(self)}


class Budget(enum.StrEnum):
    """What the episode budget of a session counts."""

    #: every trial is an episode (a session is ``episodes`` trials)
    TRIALS = "trials"
    #: Algorithm 1's listing taken literally: ``episode <- episode + 1`` only where a flight mode
    #: grades negative, so positively graded trials do not use up the budget
    FAILED = "failed"


@dataclass(frozen=True)
class ExplorationConfig:
    """One tuning session.

    Attributes
    ----------
    episodes : maximum episodes
    epsilon : probability of a random set (1 = random search, 0 = pure exploitation)
    lam : neighbourhood radius as a fraction of each weight (thesis 0.2; fine-tuning 0.1)
    heuristic : draw y weights within ``symmetry`` of the x ones
    symmetry : the heuristic's relative radius (thesis 0.1)
    seed : session seed
    budget : what ``episodes`` counts (:class:`Budget`)
    space : the search space (:class:`SearchSpace`)
    """

    episodes: int = 500
    epsilon: float = 0.5
    lam: float = 0.2
    heuristic: bool = True
    symmetry: float = 0.1
    seed: int = 0
    budget: Budget = Budget.TRIALS
    space: SearchSpace = field(default_factory=SearchSpace)

    def stored(self) -> dict[str, Any]:
        """The configuration a store keeps (the default space left out, as before it existed)."""
        d = asdict(self)
        del d["space"]
        return {**d, **self.space.stored()}

    def __post_init__(self) -> None:
        require(self.episodes >= 1, "episodes", "must be >= 1")
        require(0 <= self.epsilon <= 1, "epsilon", "must be in [0, 1]")
        require(0 <= self.lam < 1, "lam", "must be in [0, 1)")
        require(0 <= self.symmetry < 1, "symmetry", "must be in [0, 1)")


def to_weights(ints: np.ndarray, space: SearchSpace | None = None) -> np.ndarray:
    """Scaled weights (10,) of integers (10,) (units of :class:`~aerolearn.tuning.nmpc.WeightSet`)."""
    return (space or SearchSpace()).weights(ints)


def _symmetric(
    n: np.ndarray, rng: np.random.Generator, radius: float, space: SearchSpace
) -> np.ndarray:
    n = n.copy()
    for a, b in SYMMETRIC_PAIRS:
        n[b] = round(n[a] * (1.0 + rng.uniform(-radius, radius)))
    return space.clip(n)


def propose(
    cfg: ExplorationConfig, episode: int, best: np.ndarray | None
) -> tuple[np.ndarray, bool]:
    """The integer set (10,) of ``episode`` and whether it was a random draw."""
    rng = np.random.default_rng(derive_seed(cfg.seed, "episode", episode))
    sp = cfg.space
    explore = best is None or rng.uniform() < cfg.epsilon
    if explore:
        n = rng.integers(sp.int_low, sp.int_high + 1, size=10)
    else:
        n = np.round(np.asarray(best, float) * (1.0 + rng.uniform(-cfg.lam, cfg.lam, size=10)))
        n = sp.clip(n).astype(int)
    if cfg.heuristic:
        n = _symmetric(n, rng, cfg.symmetry, sp)
    return n.astype(int), bool(explore)


class Evaluator(Protocol):
    """Grades one weight set: ``(grade, info)`` given the table's positive count ``N_w``."""

    def __call__(self, weights: np.ndarray, n_positive: int) -> tuple[float, dict[str, Any]]:
        """Grade the scaled weights (10,) with tolerances decayed by ``n_positive``."""


@dataclass
class Episode:
    """A finished episode (a row of the store).

    Attributes
    ----------
    episode : index; ints : (10,) integers; weights : (10,) scaled weights
    grade : its grade (``-G_max`` when failed); random : a random draw; info : evaluator details
    wall_s : seconds the episode took
    """

    episode: int
    ints: list[int]
    weights: list[float]
    grade: float
    random: bool
    info: dict[str, Any] = field(default_factory=dict)
    wall_s: float = 0.0

    @property
    def positive(self) -> bool:
        """Whether the set entered the lookup table."""
        return self.grade > 0


class SessionStore:
    """SQLite store of sessions and their episodes (safe for several processes, WAL mode)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.db = sqlite3.connect(self.path, timeout=60.0)
        # switching a new file to WAL can answer "database is locked" at once, without waiting
        # on the busy timeout, while another process (a second Ray worker) does the same
        deadline = time.monotonic() + 60.0
        while True:
            try:
                self._create_schema()
                break
            except sqlite3.OperationalError as e:
                if "locked" not in str(e) or time.monotonic() > deadline:
                    raise
                self.db.rollback()
                time.sleep(0.05)

    def _create_schema(self) -> None:
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.execute(
            "CREATE TABLE IF NOT EXISTS sessions (name TEXT PRIMARY KEY, config TEXT NOT NULL)"
        )
        self.db.execute(
            "CREATE TABLE IF NOT EXISTS episodes (session TEXT NOT NULL, episode INTEGER NOT NULL,"
            " ints TEXT, weights TEXT, grade REAL, random INTEGER, info TEXT, wall_s REAL,"
            " PRIMARY KEY (session, episode))"
        )
        self.db.commit()

    def open_session(self, name: str, config: dict[str, Any]) -> list[Episode]:
        """Register ``name`` (or check its config matches) and return its finished episodes."""
        text = json.dumps(config, sort_keys=True)
        row = self.db.execute("SELECT config FROM sessions WHERE name=?", (name,)).fetchone()
        if row is None:
            self.db.execute("INSERT INTO sessions VALUES (?, ?)", (name, text))
            self.db.commit()
        elif row[0] != text:
            raise ValueError(f"session {name!r} exists with another configuration")
        return self.episodes(name)

    def episodes(self, name: str) -> list[Episode]:
        """Finished episodes of a session, in order."""
        rows = self.db.execute(
            "SELECT episode, ints, weights, grade, random, info, wall_s FROM episodes"
            " WHERE session=? ORDER BY episode",
            (name,),
        ).fetchall()
        return [
            Episode(
                r[0], json.loads(r[1]), json.loads(r[2]), r[3], bool(r[4]), json.loads(r[5]), r[6]
            )
            for r in rows
        ]

    def add(self, name: str, ep: Episode) -> None:
        """Commit one finished episode."""
        self.db.execute(
            "INSERT INTO episodes VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
            (
                name,
                ep.episode,
                json.dumps(ep.ints),
                json.dumps(ep.weights),
                ep.grade,
                int(ep.random),
                json.dumps(ep.info),
                ep.wall_s,
            ),
        )
        self.db.commit()

    def close(self) -> None:
        """Close the connection."""
        self.db.close()


@dataclass
class SessionResult:
    """A finished session.

    Attributes
    ----------
    name : session name; episodes : every episode; table : the positive ones (the lookup table),
    best first
    """

    name: str
    episodes: list[Episode]

    @property
    def table(self) -> list[Episode]:
        """The lookup table: positively graded episodes, best grade first."""
        return sorted((e for e in self.episodes if e.positive), key=lambda e: -e.grade)

    def summary(self) -> dict[str, float]:
        """Positive episodes, distinct positive sets (integer vectors), their mean/max grade,
        episodes/s."""
        g = [e.grade for e in self.table]
        wall = sum(e.wall_s for e in self.episodes)
        distinct = {tuple(e.ints) for e in self.table}
        return {
            "episodes": float(len(self.episodes)),
            "positive_sets": float(len(g)),
            "positive_sets_distinct": float(len(distinct)),
            "grade_mean": float(np.mean(g)) if g else math.nan,
            "grade_max": float(np.max(g)) if g else math.nan,
            "wall_s": float(wall),
            "episodes_per_s": float(len(self.episodes) / wall) if wall > 0 else math.nan,
        }


def used_budget(episodes: list[Episode], budget: Budget = Budget.TRIALS) -> int:
    """How much of a session's budget ``episodes`` used: every trial, or only the failed ones."""
    return len(episodes) if budget is Budget.TRIALS else sum(not e.positive for e in episodes)


def budget_prefix(episodes: list[Episode], n: int, budget: Budget = Budget.TRIALS) -> list[Episode]:
    """The episodes a session with budget ``n`` (same seed and settings) would have flown.

    An episode's draws depend only on the session seed, its index and the episodes before it, so
    a session of budget ``n`` is the start of any longer one: its first ``n`` trials
    (:attr:`Budget.TRIALS`), or every trial up to and including its ``n``-th failed one
    (:attr:`Budget.FAILED`). The same holds for a seeded TPE session (every trial counts).

    Raises
    ------
    ValueError : if ``episodes`` did not reach budget ``n``
    """
    require(n >= 1, "n", "must be >= 1")
    if budget is Budget.TRIALS:
        if len(episodes) < n:
            raise ValueError(f"a session of {len(episodes)} trials has no prefix of {n} trials")
        return list(episodes[:n])
    failed = 0
    for k, e in enumerate(episodes):
        failed += not e.positive
        if failed == n:
            return list(episodes[: k + 1])
    raise ValueError(f"a session with {failed} failed trials has no prefix of {n} failed trials")


def run_session(
    name: str,
    cfg: ExplorationConfig,
    evaluate: Evaluator,
    store: SessionStore,
    initial_table: list[tuple[list[int], float]] = (),  # type: ignore[assignment]
    on_episode: Callable[[Episode], None] | None = None,
) -> SessionResult:
    """Run (or resume) session ``name``: Algorithm 1 with every episode committed to ``store``.

    Parameters
    ----------
    name : session key in the store; cfg : its settings; evaluate : the grader
    store : SQLite store
    initial_table : ``(ints, grade)`` entries the table starts with (fine-tuning starts from the
        re-graded sets of a simulation session)
    on_episode : called after each committed episode
    """
    done = store.open_session(
        name, {**cfg.stored(), "initial": [[list(map(int, i)), float(g)] for i, g in initial_table]}
    )
    table: list[tuple[np.ndarray, float]] = [(np.asarray(i), float(g)) for i, g in initial_table]
    table += [(np.asarray(e.ints), e.grade) for e in done if e.positive]
    episodes = list(done)

    while used_budget(episodes, cfg.budget) < cfg.episodes:
        k = len(episodes)
        best = max(table, key=lambda t: t[1])[0] if table else None
        ints, rand = propose(cfg, k, best)
        t0 = time.perf_counter()
        weights = cfg.space.weights(ints)
        grade, info = evaluate(weights, len(table))
        ep = Episode(
            k,
            [int(v) for v in ints],
            [float(v) for v in weights],
            float(grade),
            rand,
            info,
            time.perf_counter() - t0,
        )
        store.add(name, ep)
        episodes.append(ep)
        if ep.positive:
            table.append((ints, ep.grade))
        if on_episode is not None:
            on_episode(ep)
    return SessionResult(name, episodes)


def run_tpe_session(
    name: str,
    episodes: int,
    seed: int,
    evaluate: Evaluator,
    store: SessionStore,
    heuristic: bool = True,
    space: SearchSpace | None = None,
) -> SessionResult:
    """Bayesian-optimization baseline: Optuna's TPE over the same integers, same budget and grade.

    Each trial's grade uses the tolerances decayed by the positive sets found so far, as in
    Algorithm 1; with ``heuristic`` the y integers are ``x * r`` with a suggested ``r`` in
    ``[0.9, 1.1]``. Finished trials are in ``store``; a resumed session replays them into the study
    (no finished trial is lost; TPE's own random stream then differs from an uninterrupted run).
    """
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sp = space or SearchSpace()
    stored = {"tpe": True, "episodes": episodes, "seed": seed, "heuristic": heuristic}
    done = store.open_session(name, {**stored, **sp.stored()})
    sampler = optuna.samplers.TPESampler(seed=seed % 2**32, n_startup_trials=20)
    study = optuna.create_study(direction="maximize", sampler=sampler)
    idist = optuna.distributions.IntDistribution(sp.int_low, sp.int_high)
    rdist = optuna.distributions.FloatDistribution(1 - 0.1, 1 + 0.1)
    free = [i for i in range(10) if not heuristic or i not in {b for _, b in SYMMETRIC_PAIRS}]

    def params_of(ints: list[int]) -> tuple[dict[str, Any], dict[str, Any]]:
        p: dict[str, Any] = {f"n{i}": int(ints[i]) for i in free}
        d: dict[str, Any] = {f"n{i}": idist for i in free}
        if heuristic:
            for a, b in SYMMETRIC_PAIRS:
                p[f"r{b}"] = float(np.clip(ints[b] / ints[a], 0.9, 1.1))
                d[f"r{b}"] = rdist
        return p, d

    for e in done:
        p, d = params_of(e.ints)
        study.add_trial(optuna.trial.create_trial(params=p, distributions=d, value=e.grade))
    n_pos = sum(e.positive for e in done)
    out = list(done)
    for k in range(len(done), episodes):
        trial = study.ask()
        n = np.zeros(10, int)
        for i in free:
            n[i] = trial.suggest_int(f"n{i}", sp.int_low, sp.int_high)
        if heuristic:
            for a, b in SYMMETRIC_PAIRS:
                n[b] = int(sp.clip(round(n[a] * trial.suggest_float(f"r{b}", 0.9, 1.1))))
        weights = sp.weights(n)
        t0 = time.perf_counter()
        grade, info = evaluate(weights, n_pos)
        study.tell(trial, float(grade))
        ep = Episode(
            k,
            [int(v) for v in n],
            [float(v) for v in weights],
            float(grade),
            False,
            info,
            time.perf_counter() - t0,
        )
        store.add(name, ep)
        out.append(ep)
        n_pos += ep.positive
    return SessionResult(name, out)
