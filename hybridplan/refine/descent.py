"""Exact-gradient descent of a whole front: the refinement's default method.

Each iteration takes, for every row of the front still moving, forward-difference gradients of the
objectives and tries steps along directions built from them:
- the common descent (the sum of the unit gradients), at the row's own step length and a quarter of it:
  a move that should dominate the row;
- each objective's descent with the others' projected out (shorter at equal safety, safer at equal
  length, to first order) and each safety's plain descent, at the full step: mostly trade-offs.
The row moves to the candidate that dominates it most; its step then doubles (after a full step),
and when nothing dominates it, shrinks fourfold, until it falls below `MIN_STEP` (converged). The
other feasible candidates may join the front as rows of their own: the front keeps its non-dominated
rows, thinned to its first size by hypervolume contribution, so trade-offs fill its gaps and extend
its ends.

Cost: length and potential are sums over the curve's spans, and a B-spline control point shapes at
most four spans, so the gradient of one gene costs four span walks, not a whole path. Candidates are
scored exactly: only exact values decide.

Why exact gradients: the smooth surrogates of the CasADi NLP (nlp.py) disagree with the exact
potential at the scale a converged front still has to move (benchmarks/README.md, issue 19).
Hindrance and visibility count distinct cells: piecewise constant, their gradient is taken as zero,
and a step is still accepted only if they do not get worse.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from hybridplan.model.curves import SAMPLE_SPACING, Representation
from hybridplan.model.metrics import hypervolume, non_dominated, thin_front, weakly_dominated
from hybridplan.model.objectives import ObjectiveModel
from hybridplan.search.optimize import SEARCH_SPACING

FD_STEP = 1e-4  # cells: the forward difference of a control point coordinate
# Gradients sample the curve as coarsely as the search does (chords at most 0.25 cell): smoother
# differences, and a direction is all they give; every step is scored exactly.
COARSE_SPACING = SEARCH_SPACING
FIRST_STEP = 0.1  # cells: a row's first step length (the L2 norm of the move of all its free points)
MIN_STEP = 1e-3  # cells: a row whose step length falls below this has converged
MAX_STEP = 2.0
STEP_FRACTIONS = (1.0, 0.25)  # of the row's step length, tried along the common descent
ADDITIVE = ("potential",)  # measures that are a sum over the curve's spans (length is too)
# A B-spline front is subdivided (the same curves, about twice the free points each time) until its free
# points are at most FINE_SPACING apart along the route, at most MAX_SUBDIVISIONS times (8 free points
# become 57) and to at most MAX_FINE_POINTS: more freedom is what a front that NSGA-II has converged still
# lacks, and each point more costs time; past a few hundred, the fixed costs (the representation's span
# matrices, the paths written) outgrow what the budget counts (benchmarks/README.md, issue 19).
FINE_SPACING = 1.5  # cells
MAX_SUBDIVISIONS = 3
MAX_FINE_POINTS = 256


def path_cost(route: float, spans: int, spacing: float) -> float:
    """The work of scoring one path of length `route` (cells) with `spans` spans at `spacing`, in
    microseconds as measured on this project's machine (benchmarks/README.md, "Refinement that pays":
    case_e's route, 8 to 113 free points): a part that grows with the route, larger for the exact 0.05
    spacing, and a part per span. Only ratios of it are used, so that the descent's budget follows the
    work the search did and not the evaluations it counted: an exact evaluation of a subdivided curve
    costs two to four of the search's."""
    per_cell = 0.13 if spacing < COARSE_SPACING else 0.05
    return per_cell * route + 0.15 * spans


SEARCH_OVERHEAD = 3.0  # microseconds of NSGA-II's own work per evaluation (sorting, operators), measured
SPAN_WALK_OVERHEAD = 1.4  # a path walked as separate spans costs this many times the path walked whole


@dataclass(frozen=True)
class DescentResult:
    genes: np.ndarray  # (P, 2n): the new front, feasible and non-dominated (K rows, and any kept for coverage)
    values: np.ndarray  # (P, M): its exact minimised objectives
    parent: np.ndarray  # (P,): the front member each row descends from
    changed: np.ndarray  # (P,) bool: the row is not that member itself, unchanged
    iterations: int
    work: float  # in path_cost's units
    moves: int  # steps taken by rows


class FrontDescent:
    """Objectives and their span-local gradients for one representation and objective model, with a
    count of the work done."""

    def __init__(self, rep: Representation, model: ObjectiveModel, route: float):
        self.rep, self.model = rep, model
        self.minimised_sign = np.array([1.0 if s == "min" else -1.0 for s in model.senses])
        self.graded = np.array([True, *(m in ADDITIVE for m in model.measures)])
        self.n_spans = len(rep.breaks) - 1
        self.exact_cost = path_cost(route, self.n_spans, SAMPLE_SPACING)
        self.coarse_cost = path_cost(route, self.n_spans, COARSE_SPACING)
        self.work = 0.0
        if rep.linear:
            spans = rep.spans  # (S, 4, N)
            # the spans each free point shapes (four for a B-spline; all for a natural spline)
            touched = [np.flatnonzero(np.abs(spans[:, :, k]).max(axis=1) > 0.0) for k in range(1, rep.n_points - 1)]
            # one perturbed span per (gene, span it shapes): the span and its coefficients' shift
            pairs = [(2 * k + axis, int(sp)) for k, sps in enumerate(touched) for axis in (0, 1) for sp in sps]
            self.span_of = np.array([sp for _, sp in pairs])
            self.shift = np.zeros((len(pairs), 4, 2))
            for row, (gene, sp) in enumerate(pairs):
                self.shift[row, :, gene % 2] = FD_STEP * spans[sp, :, gene // 2 + 1]
            # each gene's rows of `pairs` (consecutive: pairs run gene by gene), padded with the row past the
            # last, which `gradients` holds at zero
            counts = np.bincount([gene for gene, _ in pairs], minlength=rep.n_var)
            column = np.arange(counts.max())
            self.gene_rows = np.where(column < counts[:, None], (np.cumsum(counts) - counts)[:, None] + column,
                                      len(pairs))  # (2n, W)
            self.gradient_cost = (len(pairs) / self.n_spans + 1) * SPAN_WALK_OVERHEAD * self.coarse_cost
        else:
            self.gradient_cost = (rep.n_var + 1) * self.coarse_cost

    def score(self, genes: np.ndarray, spacing: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(minimised objectives (B, M), feasible (B,)) of `genes (B, 2n)`: exact unless `spacing`."""
        metrics = (self.model.measure_genes(self.rep, genes) if spacing is None
                   else self.model.measure_genes(self.rep, genes, spacing))
        self.work += len(genes) * (self.exact_cost if spacing is None else self.coarse_cost)
        return self.model.minimised(metrics), metrics.feasible

    def _span_values(self, coefs: np.ndarray) -> np.ndarray:
        """(B, M) minimised length and safeties of single spans `coefs (B, 4, 2)`, sampled coarsely."""
        length, safeties, _, _ = self.model.measure_coefficients(coefs[:, None], COARSE_SPACING)
        self.work += len(coefs) / self.n_spans * SPAN_WALK_OVERHEAD * self.coarse_cost
        return np.column_stack([length, safeties]) * self.minimised_sign

    def gradients(self, genes: np.ndarray) -> np.ndarray:
        """(B, M, 2n): forward differences of the minimised objectives, sampled coarsely; zero for
        non-additive measures."""
        rep = self.rep
        if not rep.linear:  # a monotone PP-spline's spans move with every waypoint: whole paths
            b, d = genes.shape
            base, _ = self.score(genes, COARSE_SPACING)
            shifted, _ = self.score((genes[:, None, :] + FD_STEP * np.eye(d)[None]).reshape(-1, d), COARSE_SPACING)
            grad = (shifted.reshape(b, d, -1) - base[:, None, :]).transpose(0, 2, 1) / FD_STEP
            return grad * self.graded[None, :, None]
        coefs = rep.coefficients(rep.control_points(genes))  # (B, S, 4, 2)
        b, s = coefs.shape[:2]
        base = self._span_values(coefs.reshape(b * s, 4, 2)).reshape(b, s, -1)
        moved = coefs[:, self.span_of] + self.shift[None]  # (B, G, 4, 2)
        values = self._span_values(moved.reshape(-1, 4, 2)).reshape(b, len(self.span_of), -1)
        # Each gene's few span differences (four for a B-spline) summed in a fixed order. A dense product with a
        # 0/1 gene-summing matrix did the same sum in 45% of the gradient's time, and in whatever order the
        # machine's BLAS kernel takes: this sum is the same on every machine and for any batch.
        diff = np.zeros((b, len(self.span_of) + 1, values.shape[2]))  # the last row stays zero: the padding
        np.subtract(values, base[:, self.span_of], out=diff[:, :-1])  # (B, G, M)
        parts = diff[:, self.gene_rows]  # (B, 2n, W, M)
        total = parts[:, :, 0].copy()
        for k in range(1, parts.shape[2]):
            total += parts[:, :, k]
        grad = total / FD_STEP  # (B, 2n, M), in the decoded free points' order
        # monotone decoding sorts the free points by x: back to the genes' order
        return _to_genes(rep, genes, grad).transpose(0, 2, 1) * self.graded[None, :, None]


def _to_genes(rep: Representation, genes: np.ndarray, grad_free: np.ndarray) -> np.ndarray:
    """Gradients in the decoded free points' order -> in the genes' order (monotone decoding sorts the
    free points by x; the sort is locally constant)."""
    if not rep.monotone:
        return grad_free
    order = rep.decoded_order(genes)
    out = np.empty_like(grad_free)
    gf = grad_free.reshape(len(genes), rep.n_free, 2, -1)
    o = out.reshape(len(genes), rep.n_free, 2, -1)
    np.put_along_axis(o, order[:, :, None, None], gf, axis=1)
    return out


def directions(grad: np.ndarray) -> np.ndarray:
    """(B, 2M + 1, D) unit directions from gradients `grad (B, M, D)` (minimised objectives): each
    objective's descent with the other gradients projected out (better in it at equal others, to first
    order), the common descent, then each objective's own descent (better in it, maybe worse in the
    others). A direction that vanishes is all zero."""
    b, m, d = grad.shape
    norms = np.linalg.norm(grad, axis=2, keepdims=True)
    unit = np.divide(grad, norms, out=np.zeros_like(grad), where=norms > 0)
    out = np.zeros((b, 2 * m + 1, d))
    for i in range(m):
        others = np.delete(unit, i, axis=1)  # (B, M-1, D)
        # remove the others' span from g_i: least squares per member (M - 1 <= 2 vectors)
        gram = others @ others.transpose(0, 2, 1) + 1e-12 * np.eye(m - 1)
        coef = np.linalg.solve(gram, others @ grad[:, i, :, None])  # (B, M-1, 1)
        out[:, i] = -(grad[:, i] - (others.transpose(0, 2, 1) @ coef)[:, :, 0])
    out[:, m] = -unit.sum(axis=1)
    out[:, m + 1:] = -grad
    n = np.linalg.norm(out, axis=2, keepdims=True)
    return np.divide(out, n, out=np.zeros_like(out), where=n > 1e-9)


def descend(rep: Representation, model: ObjectiveModel, genes: np.ndarray, max_iterations: int,
            max_work: float, reference: np.ndarray, deadline: float = np.inf, size: int = 0) -> DescentResult:
    """Descend the feasible front `genes (K, 2n)` (every row feasible) for at most `max_iterations`;
    stop before an iteration that could take the work (`path_cost`'s units) past `max_work`, or once
    `time.perf_counter()` passes `deadline`. `thin_front` at the minimised `reference` keeps the K rows
    that lose least hypervolume, plus any row needed so that every member of the front as it came is
    still weakly dominated: the hypervolume cannot fall at any reference point. With `size` above K, the
    front may grow to that many rows (a replan's few new members fill the front a fresh run would have)."""
    cap = max(len(genes), size)
    x = np.array(genes, dtype=np.float64)
    metrics = model.measure_genes(rep, x)  # scored once: the route the work is priced by, and the rows' values
    engine = FrontDescent(rep, model, float(np.median(metrics.length)))
    f = model.minimised(metrics)
    engine.work += len(x) * engine.exact_cost
    first = f.copy()  # the front as it came: every one of its members stays weakly dominated
    step = np.full(len(x), FIRST_STEP)
    origin, changed = np.arange(len(x)), np.zeros(len(x), dtype=bool)  # the front member each row comes from
    iterations = moves = 0
    # the candidates, (direction, fraction of the step): the common descent at the full step and a quarter
    # of it (nearly every move a row takes), each projected descent and each safety's plain descent at
    # the full step (they mostly make newcomers; benchmarks/README.md compares candidate sets)
    m = model.n_obj
    safeties_plain = range(m + 2, 2 * m + 1)  # directions() order: projected (m), common, plain (m)
    pairs = [(m, fr) for fr in STEP_FRACTIONS] + [(j, 1.0) for j in range(m)] + [(j, 1.0) for j in safeties_plain]
    along, fraction = np.array([j for j, _ in pairs]), np.array([fr for _, fr in pairs])
    per_row = engine.gradient_cost + len(pairs) * engine.exact_cost  # one iteration's work
    while iterations < max_iterations and time.perf_counter() < deadline:
        active = np.flatnonzero(step >= MIN_STEP)
        if len(active) == 0 or engine.work + len(active) * per_row > max_work:
            break
        iterations += 1
        dirs = directions(engine.gradients(x[active]))  # (A, J, D)
        cand_step = step[active, None] * fraction[None, :]  # (A, C)
        cand = np.clip(x[active, None, :] + dirs[:, along] * cand_step[:, :, None], rep.lower, rep.upper)
        cf, ok = engine.score(cand.reshape(-1, x.shape[1]))
        cf, ok = cf.reshape(len(active), -1, f.shape[1]), ok.reshape(len(active), -1)

        # a row moves to its most dominating candidate, and its step doubles after a full one; a row
        # with none shrinks its step
        base = f[active, None, :]
        dominating = ok & np.all(cf <= base, axis=2) & np.any(cf < base, axis=2)
        gain = np.where(dominating, np.sum((base - cf) / np.maximum(np.abs(base), 1e-9), axis=2), -np.inf)
        best = gain.argmax(axis=1)
        took = np.isfinite(gain[np.arange(len(active)), best])
        rows, picked = active[took], best[took]
        x[rows], f[rows] = cand[took, picked], cf[took, picked]
        full = fraction[picked] == 1.0
        step[rows] = np.minimum(step[rows] * np.where(full, 2.0, 1.0), MAX_STEP)
        step[active[~took]] /= 4.0
        changed[rows] = True
        moves += len(rows)

        # every other feasible candidate may join the front as a row of its own, with the step that made
        # it; the front keeps its non-dominated rows, thinned back to K
        ok[took, picked] = False
        a_idx, c_idx = np.nonzero(ok)
        grown = (np.vstack([x, cand[a_idx, c_idx]]), np.vstack([f, cf[a_idx, c_idx]]),
                 np.concatenate([step, cand_step[a_idx, c_idx]]), np.concatenate([origin, origin[active[a_idx]]]),
                 np.concatenate([changed, np.ones(len(a_idx), dtype=bool)]))
        front = non_dominated(grown[1])
        keep = front[thin_front(grown[1][front], cap, reference)]
        keep = _covering(grown[1], front, keep, first)
        # greedy thinning could in principle end below the rows it started from: then keep those
        if hypervolume(grown[1][keep], reference) >= hypervolume(f, reference):
            x, f, step, origin, changed = (a[keep] for a in grown)
    return DescentResult(x, f, origin, changed, iterations, engine.work, moves)


def _covering(values: np.ndarray, front: np.ndarray, keep: np.ndarray, first: np.ndarray) -> np.ndarray:
    """`keep` (rows of `values`), with rows of the non-dominated `front` added until every row of
    `first` is weakly dominated by a kept row (each uncovered one gets the front row that dominates it
    with the largest summed margin)."""
    kept = values[keep]
    covered = weakly_dominated(first, kept)
    extra = []
    for member in first[~covered]:
        dominators = front[np.all(values[front] <= member, axis=1)]  # never empty: the front covers `first`
        extra.append(int(dominators[np.argmax((member - values[dominators]).sum(axis=1))]))
    return np.union1d(keep, extra).astype(np.int64) if extra else keep
