"""A replan's fine work, started beside its seeding and search: the fits at the front's count
(replanning.fine_seeds) and the refined lattice's corridor paths and their fits (replanning._with_fine_lattice).

None of it depends on what the search finds, only on the new map's lattice paths: the search's front decides
only which of the corridor paths are fitted (those that add most to it). So a process forked beside the replan
(model/threads.start_beside: a GIL of its own) makes it while the seeding's fits and NSGA-II run here, in the
order the replan takes it: the fine seeds, the corridor paths, then each corridor path's fit, the paths that add
most to the kept members first. Each piece is claimed first by one side (`Claims`): when the replan comes to a
piece the process has not begun, it makes it itself, and one the process claimed but never sent (it failed; its
traceback is on stderr) is made here too. Each piece depends on its inputs alone: the replanned front is the same
to the bit wherever they were made, and without a process beside (not on Linux, HYBRIDPLAN_THREADS=1) every
piece is made here when it is asked for.

On den312d a block that broke every member of the front spent 0.33-0.43 s of a 1.1-1.3 s replan on the fine
seeds after the search (benchmarks/README.md, "The replan's fine work beside its search").
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from hybridplan.model.threads import can_fork_beside, start_beside
from hybridplan.seeding.fine_lattice import (
    CORRIDOR_PLANS,
    FinePlans,
    MemberFitter,
    fine_lattice_plans,
    gains_order,
    undominated,
)

FINE_SEEDS, CORRIDORS = 0, 1  # the pieces' places on the claims board; the corridor paths' fits follow them


class Claims:
    """Which pieces of work a side has taken: a byte each that both sides see, so that no piece is made twice
    (with no `context`, no other side: every piece is this one's)."""

    def __init__(self, count: int, context=None):
        self._taken = context.Array("b", count) if context is not None else None

    def claim(self, k: int) -> bool:
        """True if piece k was not taken and is now this side's."""
        if self._taken is None:
            return True
        with self._taken.get_lock():
            if self._taken[k]:
                return False
            self._taken[k] = 1
            return True

    def taken(self, k: int) -> bool:
        """Whether piece k was claimed by either side (never, with no other side: nothing is shared)."""
        return self._taken is not None and bool(self._taken[k])


class FineWorkAhead:
    """The replan's fine work on `scenario` (the new map at the front's count) from the new map's lattice `plans`:
    `fine_seeds()` (when `fine_seeds` is given: the function that makes them), `corridor_paths()` and
    `members(indices)` (when `corridor_fits`, the most the replan fits, is not 0), each taken from the process
    beside or made here. The process fits at most `corridor_fits` of the paths, those that add the most
    hypervolume (at `reference`) to the `known` kept members (natural objectives, or None): the replan chooses
    among those the members it holds then do not dominate, and makes any other it chooses itself."""

    def __init__(self, scenario, plans, fine_seeds: Callable[[], np.ndarray] | None, corridor_fits: int,
                 known: np.ndarray | None, reference, refit_steps):
        self._make_fine_seeds, self._corridor_fits = fine_seeds, corridor_fits
        corridors = corridor_fits > 0
        self._scenario, self._plans = scenario, plans
        self._known = np.zeros((0, 2)) if known is None else np.asarray(known, dtype=np.float64)
        self._reference = np.asarray(reference, dtype=np.float64)
        self._fitter = MemberFitter(scenario, refit_steps) if corridors else None
        self._made: dict[Any, Any] = {}  # what this side made or received, by piece
        self.beside: set[Any] = set()  # the pieces the process beside made
        self.process = self._results = None
        context = None
        if (fine_seeds is not None or corridors) and can_fork_beside():
            import multiprocessing

            context = multiprocessing.get_context("fork")
        self.claims = Claims(2 + CORRIDOR_PLANS, context)
        if context is not None:
            self._results, sent = context.Pipe(duplex=False)
            self.process = start_beside(self._work_to_pipe, (sent,), "hybridplan-replan-fine")
            sent.close()  # the child's end: when the child ends without sending, recv() raises EOFError

    def fine_seeds(self) -> np.ndarray:
        return self._take(FINE_SEEDS, self._make_fine_seeds)

    def corridor_paths(self) -> FinePlans | None:
        """fine_lattice_plans' corridor paths on the new map, before any are dropped as dominated."""
        return self._take(CORRIDORS, self._search_corridors)

    def members(self, indices: list[int]) -> np.ndarray:
        """(K, 2n) the feasible fits (MemberFitter) of the corridor paths at `indices`, in their order."""
        paths = self.corridor_paths()
        rows = [self._take(2 + k, lambda k=k: self._fitter.fit(paths.polylines[k])) for k in indices]
        rows = [genes for genes in rows if genes is not None]
        return np.array(rows).reshape(len(rows), self._scenario.representation().n_var)

    def members_beside(self) -> int:
        """How many of the corridor paths' fits the process beside made."""
        return sum(k >= 2 for k in self.beside)

    def close(self) -> None:
        if self.process is not None:
            if self.process.is_alive():
                self.process.kill()
            self.process.join()
            self._results.close()
            self.process = None

    def _search_corridors(self) -> FinePlans | None:
        return fine_lattice_plans(self._scenario, self._plans, None, supported=False)

    def _take(self, k: int, make: Callable[[], Any]) -> Any:
        """Piece k: made here if the process has not claimed it, else taken from the process (made here if it
        ended without sending it)."""
        if k in self._made:
            return self._made[k]
        if self.claims.claim(k):
            with threadpool_limits(limits=1, user_api="blas"):  # as in the process: the same sums
                self._made[k] = make()
            return self._made[k]
        while k not in self._made and self._receive():
            pass
        if k not in self._made:  # the process ended without it
            with threadpool_limits(limits=1, user_api="blas"):
                self._made[k] = make()
        else:
            self.beside.add(k)
        return self._made[k]

    def _receive(self) -> bool:
        """File the process's next piece; False if it ended without more."""
        try:
            k, made = self._results.recv()
        except EOFError:
            return False
        self._made[k] = made
        return True

    def _work_to_pipe(self, sent) -> None:
        """In the process beside: each piece it claims, in the order the replan takes them, sent when made."""
        import os
        import signal

        os.nice(10)  # on what the seeding and the search leave of the cores (as pipeline.LimitAhead's)
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C is the parent's to answer, which ends this one
        with threadpool_limits(limits=1, user_api="blas"):
            if self._make_fine_seeds is not None and self.claims.claim(FINE_SEEDS):
                sent.send((FINE_SEEDS, self._make_fine_seeds()))
            if not self._corridor_fits or not self.claims.claim(CORRIDORS):
                return
            paths = self._search_corridors()
            sent.send((CORRIDORS, paths))
            if paths is None:
                return
            # the paths that add most to the kept members: those the replan is likeliest to choose
            kept = undominated(paths, self._known)
            for j in gains_order(paths.subset(kept), self._known, self._reference, self._corridor_fits):
                k = kept[j]
                if self.claims.claim(2 + k):
                    sent.send((2 + k, self._fitter.fit(paths.polylines[k])))
