"""Statistics of an ablation, from its store and front files alone: summary.json.

Per arm: median and IQR of the final hypervolume (every arm at the scenario's one reference point),
success rate (a feasible path found), median hypervolume against evaluations with quartiles,
evaluations to reach a target (95% of the best arm's median final hypervolume) and their ratio to the
first arm's; each arm against the first: Mann-Whitney U (two-sided) and Vargha-Delaney A12, and, run k
against run k (the same seed), Wilcoxon's signed-rank test, the median ratio and the wins; and, for
potential scenarios, every arm's hypervolume as a fraction of the exact reference front's.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.stats import mannwhitneyu

from hybridplan.model.metrics import natural_hypervolume
from hybridplan.study.store import Store

TARGET_FRACTION = 0.95


def _paired(mine: dict[int, float], first: dict[int, float]) -> dict:
    """Run k against run k of the first arm (the same seed): Wilcoxon's signed-rank test (two-sided), the
    median ratio of the hypervolumes, and in how many pairs this arm's is larger. Empty without pairs."""
    from scipy.stats import wilcoxon

    ks = sorted(set(mine) & set(first))
    if not ks:
        return {}
    a, b = np.array([mine[k] for k in ks]), np.array([first[k] for k in ks])
    differ = a != b
    p = float(wilcoxon(a[differ], b[differ]).pvalue) if differ.sum() >= 1 else 1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(b > 0, a / b, np.nan)
    return {"pairs": len(ks), "wilcoxon_p": p, "larger_in": int((a > b).sum()),
            "median_ratio": float(np.nanmedian(ratio)) if np.isfinite(ratio).any() else None}


def vargha_delaney_a12(a: list[float], b: list[float]) -> float:
    """P(a run of A beats a run of B) + half the chance of a tie: 0.5 means no difference."""
    a_arr, b_arr = np.asarray(a, dtype=float)[:, None], np.asarray(b, dtype=float)[None, :]
    return float(((a_arr > b_arr).sum() + 0.5 * (a_arr == b_arr).sum()) / (a_arr.size * b_arr.size))


def quartiles(values) -> dict:
    q1, med, q3 = np.percentile(np.asarray(values, dtype=float), [25, 50, 75])
    return {"median": float(med), "q1": float(q1), "q3": float(q3), "iqr": float(q3 - q1)}


def evaluations_to(target: float, evaluations: list[int], hypervolume: list[float]) -> float | None:
    for e, h in zip(evaluations, hypervolume):
        if h >= target:
            return float(e)
    return None


def summarise(folder: str | Path, arms: list[str], scenario) -> dict:
    """Build the summary of an ablation folder (runs.sqlite + runs/<arm>/<k>/front.json)."""
    folder = Path(folder)
    store = Store(folder / "runs.sqlite")
    runs = [r for r in store.runs() if r["status"] == "done"]
    senses = scenario.objective_model().senses
    reference = scenario.hv_reference()
    out: dict = {"scenario": scenario.name, "reference_point": list(reference), "arms": {},
                 "target_fraction": TARGET_FRACTION}
    finals: dict[str, list[float]] = {}
    by_run: dict[str, dict[int, float]] = {}  # run k -> final hypervolume: run k of every arm has one seed
    curves: dict[str, list[tuple[list[int], list[float]]]] = {}
    for arm in arms:
        mine = [r for r in runs if r["arm"] == arm]
        finals[arm] = []
        curves[arm] = []
        for r in mine:
            # Recomputed from the front rather than taken from the store: every run is measured at this one
            # reference point, even if the scenario file changed between a run and its resumption.
            front = json.loads((folder / r["front_path"]).read_text())
            feasible = [[s["objectives"][n] for n in front["objectives"]] for s in front["solutions"] if s["feasible"]]
            finals[arm].append(natural_hypervolume(feasible, senses, reference))
            by_run.setdefault(arm, {})[r["k"]] = finals[arm][-1]
            prog = store.progress(arm, r["k"])
            curves[arm].append(([p[1] for p in prog], [p[2] for p in prog]))
        out["arms"][arm] = {
            "runs": len(mine), "final_hypervolume": quartiles(finals[arm]) if mine else None,
            "final_hypervolumes": finals[arm],
            "success_rate": float(np.mean([r["feasible"] for r in mine])) if mine else None,
            "median_seconds": (float(np.median([sum(json.loads(r["seconds"]).values()) for r in mine]))
                               if mine else None),
        }
        if mine:
            evals = curves[arm][0][0]
            matrix = np.array([c[1] for c in curves[arm]])
            q1, med, q3 = np.percentile(matrix, [25, 50, 75], axis=0)
            out["arms"][arm]["hypervolume_by_evaluations"] = {
                "evaluations": evals, "median": med.tolist(), "q1": q1.tolist(), "q3": q3.tolist()}
    store.close()

    medians = [out["arms"][a]["final_hypervolume"]["median"] for a in arms if out["arms"][a]["runs"]]
    target = TARGET_FRACTION * max(medians) if medians else 0.0
    out["target_hypervolume"] = target
    first = arms[0]
    for arm in arms:
        entry = out["arms"][arm]
        if not entry["runs"]:
            continue
        reach = [evaluations_to(target, e, h) for e, h in curves[arm]]
        entry["evaluations_to_target"] = reach
        hit = [r for r in reach if r is not None]
        # The median counts a run that never reached the target as infinitely slow.
        entry["median_evaluations_to_target"] = (float(np.median([r if r is not None else np.inf for r in reach]))
                                                 if hit else None)
        if entry["median_evaluations_to_target"] == float("inf"):
            entry["median_evaluations_to_target"] = None
        base = out["arms"][first].get("median_evaluations_to_target")
        mine = entry["median_evaluations_to_target"]
        entry["evaluations_to_target_ratio_vs_first"] = (mine / base) if (mine and base) else None
        if mine and not base and out["arms"][first]["runs"]:
            # The first arm's median run never reached the target within its budget, so it needs more
            # than the whole budget: the ratio is below this bound.
            budget = max(e[-1] for e, _ in curves[first] if e)
            entry["evaluations_to_target_ratio_vs_first_below"] = mine / budget
        if arm != first and finals[first] and finals[arm]:
            same = np.allclose(finals[arm], finals[arm][0]) and np.allclose(finals[first], finals[arm][0])
            entry["vs_first"] = {
                "mann_whitney_p": 1.0 if same else float(mannwhitneyu(finals[arm], finals[first],
                                                                      alternative="two-sided").pvalue),
                "a12": vargha_delaney_a12(finals[arm], finals[first]),
                **_paired(by_run.get(arm, {}), by_run.get(first, {})),
            }
    if scenario.measures == ("potential",):  # the exact front is known for length against potential only
        from hybridplan.seeding.lattice_seeds import reference_front

        ref_front = reference_front(scenario)
        ref_hv = natural_hypervolume(ref_front.values, senses, reference)
        out["exact_reference"] = {"values": ref_front.values.tolist(), "hypervolume": ref_hv}
        for arm in arms:
            if out["arms"][arm]["runs"]:
                out["arms"][arm]["fraction_of_reference"] = quartiles(np.array(finals[arm]) / ref_hv)
    return out
