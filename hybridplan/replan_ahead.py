"""A replan's work that a process beside it can make while the replan seeds and searches: the second half of
the seeding's lattice fits (stage.fit_lattice), the fits at the front's count (replanning.fine_seeds), and the
refined lattice's corridor paths and their fits (replanning._with_fine_lattice).

None of it depends on what the search finds, only on the new map's lattice paths: the search's front decides
only which of the corridor paths are fitted (those that add most to it). So a process forked once those paths
are known (model/threads.start_beside: a GIL of its own) makes it while the seeding's fits and NSGA-II run
here: the fine seeds, the seeding's fits from the last plan back (never the first) while the seeding fits
from the first (they meet in the middle; after fine seeds, the seeding has made them all), the corridor paths,
and the corridor paths' fits, those that add most to the kept members first. Each piece is claimed by one side
on a board both see (`Claims`): the replan makes a piece the process has not begun, and one the process claimed
but never sent (it failed; its traceback is on stderr). It is forked only where there is fine work (fine seeds,
or two lattice paths or more for the corridors): while it lives, the pages either side writes are copied.
The seeding's fits are a chain (each starts at the clearance margin the one before needed: fit_lattice's
first_retry); the process makes its fits from the first margin, and the seeding takes one only where the chain
starts it there too (on the held-out replan benchmark's maps, every one), else makes it itself. Each piece
depends on its inputs alone: the replanned front is the same to the bit wherever they were made, and without a
process beside (not on Linux, HYBRIDPLAN_THREADS=1) every piece is made here when it is asked for.

On den312d a block that broke every member of the front spent 0.33-0.54 s of a 1.0-1.5 s replan on the fine
seeds after the search (benchmarks/README.md, "The replan's fine work beside its search").
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from hybridplan.model.threads import can_fork_beside, end_beside, in_background, start_beside
from hybridplan.seeding.fine_lattice import (
    CORRIDOR_PLANS,
    FinePlans,
    MemberFitter,
    fine_lattice_plans,
    gains_order,
    undominated,
)
from hybridplan.seeding.stage import LatticeFitter, Seed

FINE_SEEDS, CORRIDORS = "fine seeds", "corridor paths"  # pieces; ("member", k) and ("seed fit", k) are the others


class Claims:
    """Which pieces of work a side has taken: a byte each (of `pieces`, any hashable names) that both sides see,
    so that no piece is made twice (with no `context`, no other side: every piece is this one's)."""

    def __init__(self, pieces: list, context=None):
        self._index = {piece: k for k, piece in enumerate(pieces)}
        self._taken = context.Array("b", len(pieces)) if context is not None else None

    def claim(self, piece) -> bool:
        """True if `piece` was not taken and is now this side's."""
        if self._taken is None:
            return True
        with self._taken.get_lock():
            if self._taken[self._index[piece]]:
                return False
            self._taken[self._index[piece]] = 1
            return True

    def taken(self, piece) -> bool:
        """Whether `piece` was claimed by either side (never, with no other side: nothing is shared)."""
        return self._taken is not None and bool(self._taken[self._index[piece]])


class WorkAhead:
    """A replan's work on `scenario` (the new map at the front's count) from the new map's lattice `plans`, each
    piece taken from the process beside or made here: `seed_fit(k, first_retry)` (for `seed_fits`, the seeding's
    lattice fits, when given), `fine_seeds()` (when `fine_seeds` is given: the function that makes them),
    `corridor_paths()` and `members(indices)` (when `corridor_fits`, the most the replan fits, is not 0). The
    process fits at most `corridor_fits` of the corridor paths, those that add the most hypervolume (at
    `reference`) to the `known` kept members (natural objectives, or None): the replan chooses among those the
    members it holds then do not dominate, and makes any other it chooses itself."""

    def __init__(self, scenario, plans, seed_fits: LatticeFitter | None, fine_seeds: Callable[[], np.ndarray] | None,
                 corridor_fits: int, known: np.ndarray | None, reference, refit_steps):
        self._seed_fits, self._make_fine_seeds, self._corridor_fits = seed_fits, fine_seeds, corridor_fits
        self._scenario, self._plans = scenario, plans
        self._known = np.zeros((0, 2)) if known is None else np.asarray(known, dtype=np.float64)
        self._reference = np.asarray(reference, dtype=np.float64)
        self._fitter = MemberFitter(scenario, refit_steps) if corridor_fits else None
        self._made: dict[Any, Any] = {}  # what this side made or received, by piece
        self._sent: set[Any] = set()  # the pieces received from the process
        self.beside: set[Any] = set()  # the pieces the process beside made that this side took
        self.process = self._results = None
        count = seed_fits.count if seed_fits is not None else 0
        pieces = [FINE_SEEDS, CORRIDORS, *(("member", k) for k in range(CORRIDOR_PLANS)),
                  *(("seed fit", k) for k in range(count))]
        context = None
        # Only for the fine work: while the process lives, each page either side writes first is copied, which a
        # replan pays for. With the seeding's fits alone to make (the TurtleBot3 map: eight quick fits, one of
        # them made beside) a process that slept cost the replan 0.15 s (1.26 s against 1.11), one that
        # worked 0.09 s. The corridors need two lattice paths or more (each is searched at the trade-off of its
        # neighbours): den312d's opened door left one, and the process only slowed the replan (1.30 x).
        corridor_work = corridor_fits > 0 and plans is not None and len(plans.polylines) >= 2
        if (fine_seeds is not None or corridor_work) and can_fork_beside():
            import multiprocessing

            context = multiprocessing.get_context("fork")
        self.claims = Claims(pieces, context)
        if context is not None:
            self._results, sent = context.Pipe(duplex=False)
            self.process = start_beside(self._work_to_pipe, (sent,), "hybridplan-replan-ahead")
            sent.close()  # the child's end: when the child ends without sending, recv() raises EOFError

    def seed_fit(self, k: int, first_retry: int) -> Seed | None:
        """The seeding's k-th lattice fit from `first_retry` if the process made it (from the first margin:
        only that), else None: the seeding makes it."""
        piece = ("seed fit", k)
        if self._seed_fits is None or self.claims.claim(piece) or first_retry != 1:
            return None
        fit = self._received(piece)
        if fit is not None:
            self.beside.add(piece)
        return fit

    def fine_seeds(self) -> np.ndarray:
        return self._take(FINE_SEEDS, self._make_fine_seeds)

    def corridor_paths(self) -> FinePlans | None:
        """fine_lattice_plans' corridor paths on the new map, before any are dropped as dominated."""
        return self._take(CORRIDORS, self._search_corridors)

    def members(self, indices: list[int]) -> np.ndarray:
        """(K, 2n) the feasible fits (MemberFitter) of the corridor paths at `indices`, in their order."""
        paths = self.corridor_paths()
        rows = [self._take(("member", k), lambda k=k: self._fitter.fit(paths.polylines[k])) for k in indices]
        rows = [genes for genes in rows if genes is not None]
        return np.array(rows).reshape(len(rows), self._scenario.representation().n_var)

    def beside_count(self, kind: str) -> int:
        """How many pieces of `kind` ("member", "seed fit") the process beside made."""
        return sum(isinstance(piece, tuple) and piece[0] == kind for piece in self.beside)

    def close(self) -> None:
        if self.process is not None:
            end_beside(self.process, self._results)
            self.process = None

    def _search_corridors(self) -> FinePlans | None:
        return fine_lattice_plans(self._scenario, self._plans, None, supported=False)

    def _take(self, piece, make: Callable[[], Any]) -> Any:
        """`piece`: made here if the process has not claimed it, else taken from the process (made here if it
        ended without sending it)."""
        if piece not in self._made and not self.claims.claim(piece):
            self._received(piece)
        if piece not in self._made:
            with threadpool_limits(limits=1, user_api="blas"):  # as in the process: the same sums
                self._made[piece] = make()
        elif piece in self._sent:
            self.beside.add(piece)
        return self._made[piece]

    def _received(self, piece) -> Any:
        """`piece` as the process sent it (the pieces it sent before it are filed too), or None if it ended
        without sending it."""
        while piece not in self._made:
            try:
                sent_piece, made = self._results.recv()
            except EOFError:
                return None
            self._made[sent_piece] = made
            self._sent.add(sent_piece)
        return self._made[piece]

    def _work_to_pipe(self, sent) -> None:
        """In the process beside: each piece it claims, in the order the replan takes them, sent when made."""
        in_background()  # on what the seeding and the search leave of the cores
        with threadpool_limits(limits=1, user_api="blas"):
            # The fine seeds first, where there are any: they take longer than the search they are made beside
            # (den312d, every member broken: 0.3-0.5 s against 0.3-0.4), and made after the seeding's fits they
            # kept the replan waiting (1.07-1.11 x its time); the seeding then has made its fits itself.
            if self._make_fine_seeds is not None and self.claims.claim(FINE_SEEDS):
                sent.send((FINE_SEEDS, self._make_fine_seeds()))
            if self._seed_fits is not None:  # from the last back, until it meets the seeding (which makes the first)
                for k in reversed(range(1, self._seed_fits.count)):
                    if not self.claims.claim(("seed fit", k)):
                        break
                    sent.send((("seed fit", k), self._seed_fits.fit(k)))
            if not self._corridor_fits or not self.claims.claim(CORRIDORS):
                return
            paths = self._search_corridors()
            sent.send((CORRIDORS, paths))
            if paths is None:
                return
            # the paths that add most to the kept members: those the replan is likeliest to choose
            kept = undominated(paths, self._known)
            for j in gains_order(paths.subset(kept), self._known, self._reference, self._corridor_fits):
                if self.claims.claim(("member", kept[j])):
                    sent.send((("member", kept[j]), self._fitter.fit(paths.polylines[kept[j]])))
