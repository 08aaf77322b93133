"""The PDF report of an ablation folder, from summary.json and the runs' front files alone."""

from __future__ import annotations

import json
import math
import textwrap
from pathlib import Path

import numpy as np

from hybridplan.io.atomic import atomic_path
from hybridplan.report.figures import PALETTE


def arm_colours(arms: list[str]) -> dict[str, str]:
    return {a: PALETTE[k % len(PALETTE)] for k, a in enumerate(arms)}


def median_attainment(fronts: list[np.ndarray]) -> np.ndarray:
    """The 50% attainment surface of several fronts (each (K, 2), minimised) as step points (S, 2).

    At each first-objective value x, every run attains the best second objective among its points with
    first objective <= x; the surface takes the ceil(n/2)-th smallest of those, i.e. what at least half
    of the runs attain (the empirical attainment function at level 1/2).
    """
    fronts = [np.asarray(f, dtype=float).reshape(-1, 2) for f in fronts]
    n = len(fronts)
    if n == 0 or all(len(f) == 0 for f in fronts):
        return np.zeros((0, 2))
    xs = np.unique(np.concatenate([f[:, 0] for f in fronts if len(f)]))
    best = np.full((n, len(xs)), np.inf)
    for r, f in enumerate(fronts):
        for x, y in f:
            best[r, xs >= x] = np.minimum(best[r, xs >= x], y)
    level = math.ceil(n / 2) - 1
    surface = np.sort(best, axis=0)[level]
    ok = np.isfinite(surface)
    return np.column_stack([xs[ok], surface[ok]])


def ablation_data(folder: Path) -> dict:
    """summary.json plus, per arm, the feasible fronts of its runs (natural units)."""
    summary = json.loads((folder / "summary.json").read_text())
    fronts: dict[str, list[np.ndarray]] = {}
    for arm in summary["arms"]:
        fronts[arm] = []
        for path in sorted((folder / "runs" / arm).glob("*/front.json"), key=lambda p: int(p.parent.name)):
            data = json.loads(path.read_text())
            names = list(data["objectives"])
            fronts[arm].append(np.array([[s["objectives"][n] for n in names] for s in data["solutions"]
                                         if s["feasible"]]).reshape(-1, len(names)))
            summary.setdefault("names", names)
            summary.setdefault("senses", [data["objectives"][n] for n in names])
    summary["fronts"] = fronts
    return summary


def attainment_data(data: dict) -> tuple[dict[str, np.ndarray], np.ndarray | None]:
    """What the attainment page draws, from `ablation_data`: each arm's median attainment surface in
    length and the first safety measure (natural units), and the exact reference front (or None)."""
    sign = np.array([1.0 if s == "min" else -1.0 for s in data.get("senses", ["min", "min"])])[:2]
    surfaces = {arm: median_attainment([f[:, :2] * sign for f in data["fronts"][arm]]) * sign
                for arm in data["arms"]}
    reference = np.array(data["exact_reference"]["values"]) if "exact_reference" in data else None
    return surfaces, reference


def ratio_text(arm: dict) -> str:
    """Evaluations-to-target ratio against the first arm: a number, a bound '< x', or '-'."""
    if arm.get("evaluations_to_target_ratio_vs_first") is not None:
        return f"{arm['evaluations_to_target_ratio_vs_first']:.2f}"
    if arm.get("evaluations_to_target_ratio_vs_first_below") is not None:
        return f"< {arm['evaluations_to_target_ratio_vs_first_below']:.2f}"
    return "-"


def _paired_text(vs: dict) -> str:
    """Run k against run k of the first arm: Wilcoxon's p, the median ratio, the pairs this arm wins."""
    if not vs.get("pairs"):
        return "-"
    ratio = "-" if vs["median_ratio"] is None else f"{vs['median_ratio']:.4f}"
    return f"{vs['wilcoxon_p']:.3g} / {ratio} / {vs['larger_in']} of {vs['pairs']}"


def stats_rows(summary: dict) -> list[list[str]]:
    def fmt(v, spec=".4g"):
        return "-" if v is None else format(v, spec)

    rows = []
    for arm, s in summary["arms"].items():
        hv = s.get("final_hypervolume") or {}
        vs = s.get("vs_first", {})
        frac = s.get("fraction_of_reference", {})
        rows.append([arm, str(s["runs"]), fmt(hv.get("median")), fmt(hv.get("iqr")),
                     fmt(s.get("success_rate"), ".2f"), fmt(s.get("median_evaluations_to_target"), ".0f"),
                     ratio_text(s), fmt(vs.get("mann_whitney_p"), ".3g"),
                     fmt(vs.get("a12"), ".2f"), _paired_text(vs), fmt(frac.get("median"), ".3f")])
    return rows


def write_ablation_report(folder: str | Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.backends.backend_pdf import PdfPages

    folder = Path(folder)
    data = ablation_data(folder)
    arms = list(data["arms"])
    colours = arm_colours(arms)
    target = folder / "report.pdf"
    plt.rcParams.update({"font.size": 9, "pdf.fonttype": 42})
    with atomic_path(target) as tmp, PdfPages(tmp) as pdf:
        fig = plt.figure(figsize=(11.69, 8.27))
        fig.text(0.05, 0.93, f"hybridplan ablation: {data['scenario']}", fontsize=16, weight="bold")
        intro = (f"arms {', '.join(arms)}; runs per arm {max(s['runs'] for s in data['arms'].values())}; "
                 f"reference point {data['reference_point']}; target = {data['target_fraction']:.0%} of the best "
                 f"arm's median final hypervolume = {data['target_hypervolume']:.4g}. p and A12 compare each arm "
                 "with the first (Mann-Whitney U two-sided; A12 > 0.5: the arm's runs tend to be better); "
                 "paired: run k against the first arm's run k, the same seed (Wilcoxon signed-rank p / median "
                 "HV ratio / pairs where the arm is better).")
        for k, line in enumerate(textwrap.wrap(intro, 150)):
            fig.text(0.05, 0.88 - 0.03 * k, line, fontsize=9)
        ax = fig.add_axes([0.05, 0.1, 0.9, 0.65])
        ax.axis("off")
        header = ["arm", "runs", "median HV", "IQR", "success", "evals to target", "ratio vs first", "p", "A12",
                  "paired", "fraction of exact ref"]
        table = ax.table(cellText=stats_rows(data), colLabels=header, loc="upper center", cellLoc="right")
        table.auto_set_font_size(False)
        table.set_fontsize(9)
        table.scale(1, 1.5)
        pdf.savefig(fig)
        plt.close(fig)

        fig, ax = plt.subplots(figsize=(8.27, 5.8))
        for arm in arms:
            curve = data["arms"][arm].get("hypervolume_by_evaluations")
            if curve:
                ax.plot(curve["evaluations"], curve["median"], color=colours[arm], label=arm)
                ax.fill_between(curve["evaluations"], curve["q1"], curve["q3"], color=colours[arm], alpha=0.2)
        ax.axhline(data["target_hypervolume"], color="0.4", linestyle=":", label="target")
        ax.set_xlabel("evaluations")
        ax.set_ylabel("hypervolume (median, interquartile band)")
        ax.set_title("hypervolume against evaluations")
        ax.grid(True, linewidth=0.3)
        ax.legend()
        pdf.savefig(fig)
        plt.close(fig)

        fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11.69, 5.5))
        box = ax1.boxplot([data["arms"][a]["final_hypervolumes"] for a in arms], patch_artist=True)
        ax1.set_xticks(range(1, len(arms) + 1), arms)
        for patch, arm in zip(box["boxes"], arms):
            patch.set_facecolor(colours[arm])
            patch.set_alpha(0.6)
        ax1.set_ylabel("final hypervolume")
        ax1.set_title("final hypervolume per run")
        for k, arm in enumerate(arms):
            reach = [r for r in data["arms"][arm].get("evaluations_to_target", []) if r is not None]
            ax2.scatter([k + 1] * len(reach), reach, color=colours[arm], s=20)
            med = data["arms"][arm].get("median_evaluations_to_target")
            if med is not None:
                ax2.hlines(med, k + 0.7, k + 1.3, color=colours[arm], linewidth=2)
            ax2.annotate(f"success {data['arms'][arm]['success_rate']:.0%}", (k + 1, 0),
                         xycoords=("data", "axes fraction"), xytext=(0, 4), textcoords="offset points",
                         ha="center", fontsize=8)
        ax2.set_xticks(range(1, len(arms) + 1), arms)
        ax2.set_ylabel("evaluations to reach the target (runs; bar = median)")
        ax2.set_title("evaluations to the target")
        fig.tight_layout()
        pdf.savefig(fig)
        plt.close(fig)

        fig, ax = plt.subplots(figsize=(8.27, 6.2))
        # Drawn in length and the first safety measure; with more objectives, a projection.
        surfaces, ref = attainment_data(data)
        for arm in arms:
            if len(surfaces[arm]):
                ax.step(surfaces[arm][:, 0], surfaces[arm][:, 1], where="post", color=colours[arm],
                        label=f"{arm} (median)")
        if ref is not None:
            ax.step(ref[:, 0], ref[:, 1], where="post", color="black", linestyle="--", label="exact reference")
        names = data.get("names", ["length", "safety"])
        ax.set_xlabel(names[0])
        ax.set_ylabel(names[1])
        ax.set_title("median attainment surfaces" if len(names) == 2 else
                     f"median attainment surfaces in {names[0]} and {names[1]}")
        ax.grid(True, linewidth=0.3)
        ax.legend()
        pdf.savefig(fig)
        plt.close(fig)
    return target
