"""Exact-gradient descent of a whole front: the refinement's default method.

Each iteration takes, for every row of the front still moving, forward-difference gradients of the
objectives and tries steps along directions built from them:
- each objective's own descent with the others' projected out (shorten at equal safety, safer at
  equal length, to first order), and the common descent (the sum of the unit gradients): moves that
  should dominate the row;
- each objective's plain descent: trade-offs, better in one and maybe worse in another.
Each dominating direction is tried at the row's own step length and a quarter of it, a trade-off at
the full step. The row moves to the
candidate that dominates it most; its step then doubles (after a full step), and when nothing
dominates it, shrinks fourfold, until it falls below `MIN_STEP` (converged). The other feasible
candidates may join the front as rows of their own: the front keeps its non-dominated rows, thinned
to its first size by hypervolume contribution, so trade-offs fill its gaps and extend its ends.

Cost: length and potential are sums over the curve's spans, and a B-spline control point shapes at
most four spans, so the gradient of one gene costs four span walks, not a whole path. Candidates are
scored exactly: only exact values decide.

Why exact gradients: the smooth surrogates of the CasADi NLP (refine.py) disagree with the exact
potential at the scale a converged front still has to move (benchmarks/README.md, issue 19).
Hindrance and visibility count distinct cells: piecewise constant, their gradient is taken as zero,
and a step is still accepted only if they do not get worse.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from hybridplan.curves import Representation
from hybridplan.metrics import hypervolume, non_dominated, thin_front
from hybridplan.objectives import ObjectiveModel
from hybridplan.optimize import SEARCH_SPACING

FD_STEP = 1e-4  # cells: the forward difference of a control point coordinate
# Gradients sample the curve as coarsely as the search does (chords at most 0.25 cell): smoother
# differences, and a direction is all they give; every step is scored exactly.
COARSE_SPACING = SEARCH_SPACING
FIRST_STEP = 0.1  # cells: a row's first step length (the L2 norm of the move of all its free points)
MIN_STEP = 1e-3  # cells: a row whose step length falls below this has converged
MAX_STEP = 2.0
STEP_FRACTIONS = (1.0, 0.25)  # of the row's step length, tried along each dominating direction
ADDITIVE = ("potential",)  # measures that are a sum over the curve's spans (length is too)
# A B-spline front is subdivided (the same curves, about twice the free points each time) until its free
# points are at most FINE_SPACING apart along the route, at most MAX_SUBDIVISIONS times (8 free points
# become 57): more freedom is what a front that NSGA-II has converged still lacks, and each point more
# costs time (benchmarks/README.md, issue 19).
FINE_SPACING = 1.5  # cells
MAX_SUBDIVISIONS = 3


@dataclass(frozen=True)
class DescentResult:
    genes: np.ndarray  # (P, 2n), P <= K: the new front, feasible and non-dominated
    values: np.ndarray  # (P, M): its exact minimised objectives
    parent: np.ndarray  # (P,): the front member each row descends from
    changed: np.ndarray  # (P,) bool: the row is not that member itself, unchanged
    iterations: int
    evaluations: float  # path evaluations (a span counts 1 / S of a path)
    moves: int  # steps taken by rows


class FrontDescent:
    """Objectives and their span-local gradients for one representation and objective model, with a
    count of the work done."""

    def __init__(self, rep: Representation, model: ObjectiveModel):
        self.rep, self.model = rep, model
        self.minimised_sign = np.array([1.0 if s == "min" else -1.0 for s in model.senses])
        self.graded = np.array([True, *(m in ADDITIVE for m in model.measures)])
        self.evaluations = 0.0
        if rep.linear:
            spans = rep.spans  # (S, 4, N)
            self.n_spans = len(spans)
            # the spans each free point shapes (four for a B-spline; all for a natural spline)
            touched = [np.flatnonzero(np.abs(spans[:, :, k]).max(axis=1) > 0.0) for k in range(1, rep.n_points - 1)]
            # one perturbed span per (gene, span it shapes): the span, its coefficients' shift, and a
            # matrix that sums each gene's span differences into its gradient
            pairs = [(2 * k + axis, int(sp)) for k, sps in enumerate(touched) for axis in (0, 1) for sp in sps]
            self.span_of = np.array([sp for _, sp in pairs])
            self.shift = np.zeros((len(pairs), 4, 2))
            for row, (gene, sp) in enumerate(pairs):
                self.shift[row, :, gene % 2] = FD_STEP * spans[sp, :, gene // 2 + 1]
            self.to_gene = np.zeros((len(pairs), rep.n_var))
            self.to_gene[np.arange(len(pairs)), [gene for gene, _ in pairs]] = 1.0 / FD_STEP
            self.gradient_cost = len(pairs) / self.n_spans + 1  # path evaluations
        else:
            self.gradient_cost = rep.n_var + 1

    def score(self, genes: np.ndarray, spacing: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(minimised objectives (B, M), feasible (B,)) of `genes (B, 2n)`: exact unless `spacing`."""
        metrics = (self.model.measure_genes(self.rep, genes) if spacing is None
                   else self.model.measure_genes(self.rep, genes, spacing))
        self.evaluations += len(genes)  # about the same work at any spacing: cell crossings dominate
        return self.model.minimised(metrics), metrics.feasible

    def _span_values(self, coefs: np.ndarray) -> np.ndarray:
        """(B, M) minimised length and safeties of single spans `coefs (B, 4, 2)`, sampled coarsely."""
        length, safeties, _, _ = self.model.measure_coefficients(coefs[:, None], COARSE_SPACING)
        self.evaluations += len(coefs) / self.n_spans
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
        diff = values - base[:, self.span_of]  # (B, G, M)
        grad = diff.transpose(0, 2, 1) @ self.to_gene  # (B, M, 2n), in the decoded free points' order
        # monotone decoding sorts the free points by x: back to the genes' order
        return _to_genes(rep, genes, grad.transpose(0, 2, 1)).transpose(0, 2, 1) * self.graded[None, :, None]


def _to_genes(rep: Representation, genes: np.ndarray, grad_free: np.ndarray) -> np.ndarray:
    """Gradients in the decoded free points' order -> in the genes' order (monotone decoding sorts the
    free points by x; the sort is locally constant)."""
    if not rep.monotone:
        return grad_free
    free = genes.reshape(len(genes), rep.n_free, 2)
    order = np.argsort(free[:, :, 0] * (1.0 if rep.goal[0] >= rep.start[0] else -1.0), axis=1, kind="stable")
    out = np.empty_like(grad_free)
    gf = grad_free.reshape(len(genes), rep.n_free, 2, -1)
    o = out.reshape(len(genes), rep.n_free, 2, -1)
    np.put_along_axis(o, order[:, :, None, None], gf, axis=1)
    return out


def directions(grad: np.ndarray) -> np.ndarray:
    """(B, 2M + 1, D) unit directions from gradients `grad (B, M, D)` (minimised objectives): each
    objective's descent with the other gradients projected out (dominating moves, to first order),
    the common descent, then each objective's own descent (a trade-off: better in it, maybe worse in
    the others, for the front's gaps and ends). A direction that vanishes is all zero."""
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
            max_evaluations: float, reference: np.ndarray, deadline: float = np.inf) -> DescentResult:
    """Descend the feasible front `genes (K, 2n)` (every row feasible) for at most `max_iterations`;
    stop before an iteration that could take the evaluations (exact path evaluations) past
    `max_evaluations`, or once `time.perf_counter()` passes `deadline`. The front never holds more
    than K rows: `thin_front` at the minimised `reference` keeps the K that lose least hypervolume."""
    engine = FrontDescent(rep, model)
    cap = len(genes)
    x = np.array(genes, dtype=np.float64)
    f, _ = engine.score(x)
    step = np.full(cap, FIRST_STEP)
    origin, changed = np.arange(cap), np.zeros(cap, dtype=bool)  # the front member each row comes from
    iterations = moves = 0
    # the candidates: (direction, fraction of the step) pairs; trade-offs only at the full step
    m = model.n_obj
    pairs = [(j, fr) for j in range(m + 1) for fr in STEP_FRACTIONS] + [(j, 1.0) for j in range(m + 1, 2 * m + 1)]
    along, fraction = np.array([j for j, _ in pairs]), np.array([fr for _, fr in pairs])
    per_row = engine.gradient_cost + len(pairs)  # one iteration's evaluations
    while iterations < max_iterations and time.perf_counter() < deadline:
        active = np.flatnonzero(step >= MIN_STEP)
        if len(active) == 0 or engine.evaluations + len(active) * per_row > max_evaluations:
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
        keep = non_dominated(grown[1])
        keep = keep[thin_front(grown[1][keep], cap, reference)]
        # greedy thinning could in principle end below the rows it started from: then keep those
        if hypervolume(grown[1][keep], reference) >= hypervolume(f, reference):
            x, f, step, origin, changed = (a[keep] for a in grown)
    return DescentResult(x, f, origin, changed, iterations, engine.evaluations, moves)
