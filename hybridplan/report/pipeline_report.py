"""The PDF report of a pipeline folder, built from its front.json alone (matplotlib PdfPages, vector)."""

from __future__ import annotations

import contextlib
import datetime as dt
import logging
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hybridplan._version import __version__
from hybridplan.io.atomic import atomic_path
from hybridplan.model.metrics import Representatives, representatives
from hybridplan.report.figures import draw_front, draw_map, draw_paths, front_data, map_data, objective_pairs

if TYPE_CHECKING:  # fronts are read and written above the reports (front.py) and handed in; annotations only
    from hybridplan.front import Front

ROWS_PER_TABLE_PAGE = 56


def representative_names(reps: Representatives, names: tuple[str, ...]) -> list[tuple[str, int]]:
    """(label, index) of each representative path: shortest, knee, safest (one per safety measure)."""
    if len(names) == 2:
        return [("shortest", reps.shortest), ("knee", reps.knee), ("safest", reps.safest)]
    return [("shortest", reps.shortest), ("knee", reps.knee),
            *((f"best {n}", k) for n, k in zip(names[1:], reps.extremes[1:]))]


@dataclass(frozen=True)
class ConvergenceData:
    generation: np.ndarray
    evaluations: np.ndarray
    hypervolume: np.ndarray
    feasible_fraction: np.ndarray


def convergence_data(front: Front) -> ConvergenceData:
    pop = float(front.run.get("pop_size", 1)) or 1.0
    h = front.history
    return ConvergenceData(np.array([r.generation for r in h]), np.array([r.evaluations for r in h]),
                           np.array([r.hypervolume for r in h]), np.array([r.feasible / pop for r in h]))


def draw_convergence(ax, data: ConvergenceData):
    ax.plot(data.evaluations, data.hypervolume, color="#0072B2", label="hypervolume")
    ax.set_xlabel("evaluations")
    ax.set_ylabel("hypervolume of the feasible front", color="#0072B2")
    ax.grid(True, linewidth=0.3)
    twin = ax.twinx()
    twin.plot(data.evaluations, data.feasible_fraction, color="#D55E00", linestyle="--", label="feasible")
    twin.set_ylabel("feasible fraction of the population", color="#D55E00")
    twin.set_ylim(-0.02, 1.02)
    return ax


def _frame_text(scen: dict) -> str:
    frame = scen.get("map_frame")
    if not frame:
        return ""
    return f"   (cells; map frame: {frame['resolution']:g} m a cell, origin {frame['origin']})"


def _optimum_lines(front: Front) -> list[str]:
    """For a .scen task: the front's shortest feasible length beside the line's optimal 8-connected one."""
    optimum = front.scenario.get("octile_optimum")
    if optimum is None:
        return []
    lengths = [s.objectives[0] for s in front.solutions if s.feasible]
    shortest = f"{min(lengths):.3f}" if lengths else "none feasible"
    return [f"Moving AI .scen optimum (8-connected, no corner cutting): {optimum:.3f}   front's shortest: {shortest}"]


def _vehicle_text(scen: dict) -> str:
    """The body the paths keep clear and the potential field's model, as the run used them."""
    vehicle = scen.get("vehicle", {})
    radius = vehicle.get("radius", 0.0)
    text = (f"vehicle radius {radius:.4g} cells" + (f" ({vehicle['radius_m']:.4g} m)" if "radius_m" in vehicle else "")
            if radius else "vehicle: a point (radius 0)")
    turning = vehicle.get("min_turning_radius")
    if turning:  # the bound in force (none: recorded as 0, or absent in older fronts)
        text += (f"; turns no tighter than {turning:.4g} cells"
                 + (f" ({vehicle['min_turning_radius_m']:.4g} m)" if vehicle.get("min_turning_radius_m") else "")
                 + f" ({vehicle.get('turning_source', 'the scenario')})")
    elif turning is not None:
        text += "; no turning bound"
    constants = scen.get("constants", {})
    if constants.get("potential_model") == "inflation":
        metres = scen.get("map_frame", {}).get("resolution")
        reach = constants["inflation_radius"]
        text += (f"; potential: nav2's inflation model, inflation_radius {reach:.4g} cells"
                 + (f" ({reach * metres:.4g} m)" if metres else "")
                 + f", cost_scaling_factor {constants['cost_scaling_factor']:.4g} per cell")
    else:
        text += "; potential: the paper's field"
    return text


def summary_lines(front: Front) -> list[str]:
    """The first page's text: scenario, options, seeding, timings."""
    scen, run = front.scenario, front.run
    rep = scen.get("representation", {})
    obstacles = sum(row.count("@") for row in scen["rows"])
    seconds = run.get("seconds", {})
    lines = [
        f"scenario: {scen['name']}   map {scen['width']} x {scen['height']} cells, {obstacles} obstacle cells",
        f"start {tuple(scen['start'])}   goal {tuple(scen['goal'])}" + _frame_text(scen),
        *_optimum_lines(front),
        "objectives: " + ", ".join(f"{n} ({sense})" for n, sense in front.objectives.items()),
        _vehicle_text(scen),
        f"representation: {rep.get('kind', '?')} with {rep.get('control_points', '?')} free points, "
        f"{'x-monotone' if rep.get('monotone') else 'non-monotone'}"
        + (f"; chosen by \"auto\": {rep['auto']['reason']}" if rep.get("auto") else ""),
        f"{run.get('algorithm', 'nsga2').upper()}: population {run.get('pop_size')} x "
        f"{run.get('generations')} generations = {run.get('evaluations')} evaluations; "
        f"operators {run.get('operators', {})}",
        f"seed {run.get('seed')}   initial population: {run.get('seed_with')}   refinement: {run.get('refine')}",
    ]
    seeding = run.get("seeding")
    if seeding and seeding.get("tries"):
        stop = (f" ({seeding['iterations']} iterations, stopped by {seeding['stopped_by']}"
                f"{': the same seed may not repeat' if seeding['stopped_by'] == 'time guard' else ''})"
                if seeding.get("stopped_by") else "")
        lines.append(f"seeding ({seeding['planner']}): {seeding['classes_found']} homotopy classes in "
                     f"{seeding['tries']} plans{stop}; {seeding['seeds_feasible']} of {seeding['seeds']} fitted "
                     f"seeds feasible, {seeding['seeds_kept_class']} kept their class")
    refinement = run.get("refinement") or {}
    if refinement.get("method") == "descent" and refinement.get("control_points"):
        counts = refinement["control_points"]
        share = refinement["work"] / max(refinement["search_work"], 1)
        lines.append(f"refinement (exact-gradient descent): {refinement['iterations']} iterations, "
                     f"{share:.0%} of the search's work, {refinement['refined_on_front']} refined members "
                     f"on the front" + ("" if counts["search"] == counts["front"] else
                                         f"; the search's {counts['search']} free points subdivided into "
                                         f"{counts['front']} (the same curves)"))
    lattice = (seeding or {}).get("lattice")
    if lattice:
        lines.append(f"seeding (lattice): {lattice['front']} front of {lattice['front_size']} grid paths "
                     f"({lattice['proxy']}); {lattice['members_fitted']} fitted, {lattice['feasible']} feasible, "
                     f"{lattice['kept']} kept (feasible and in their class)")
    lines += _limit_lines(run) + _fine_lattice_lines(run)
    feasible = sum(s.feasible for s in front.solutions)
    values = front.values
    if not feasible:  # the outcome first: what follows describes paths that cross obstacles
        least = min((s.crossings for s in front.solutions), default=0)
        lines.insert(0, f"NO FEASIBLE PATH FOUND: every path on this front crosses obstacle cells (the least "
                        f"infeasible crosses {least}); exit status 3")
    source = scen.get("hv_reference", {}).get("source")
    lines += [
        f"front: {len(front.solutions)} solutions, {feasible} feasible; classes {run.get('homotopy_classes_on_front')}",
        "   ".join(f"{n} {values[:, k].min():.4f} .. {values[:, k].max():.4f}" for k, n in enumerate(front.names)),
        f"hypervolume reference point: {tuple(round(v, 3) for v in front.reference_point)}"
        + (f" ({source})" if source else ""),
        "seconds: " + ", ".join(f"{k} {v:.2f}" for k, v in seconds.items()),
        f"hybridplan {__version__}; report made {dt.datetime.now().isoformat(timespec='seconds')}",
    ]
    return lines


def _limit_lines(run: dict) -> list[str]:
    """What the limit seeding source and the clearance's epigraph NLP did, and their share of the run's time."""
    limit = (run.get("seeding") or {}).get("limit")
    refinement = run.get("refinement") or {}
    nlp = refinement.get("nlp") or (refinement if refinement.get("method") == "epigraph" else {})
    members = refinement.get("limit_members") or {}
    if not limit and not nlp:
        return []
    total = max(sum(run.get("seconds", {}).values()), 1e-9)
    lines = []
    if limit:
        if limit.get("why"):
            lines.append(f"seeding (limit): {limit['why']}")
        else:
            spent = limit["seconds"] + limit.get("seconds_fitting", 0.0)
            turning = (f", {limit['turned']} of them turning no tighter than {limit['turning_radius']:.4g} cells"
                       if limit.get("turning_radius") else "")
            # fitted beside (pipeline.LimitAhead), those fits cost the run only the wait for them
            beside = f", {limit['fitted_beside']} fitted beside the planners" if limit.get("fitted_beside") else ""
            lines.append(f"seeding (limit): the exact shortest paths keeping {len(limit['levels'])} clearance "
                         f"levels{turning}, the widest {limit['widest'][0]:.4g} cells (no path keeps more than "
                         f"{limit['widest'][1]:.4g}); {limit['kept']} kept as seeds{beside}; {spent:.2f} s, "
                         f"{spent / total:.0%} of the run")
    if nlp or members:
        spent = float(nlp.get("seconds", 0.0)) + float(members.get("seconds", 0.0))
        accepted = nlp.get("accepted", 0)
        # made beside the search (pipeline.LimitAhead), the members cost the run only the wait for them
        beside = f" (beside the search, in {members['seconds_computing']:.2f} s)" if members.get("ahead") else ""
        lines.append(f"refinement (clearance epigraph NLP): {members.get('count', 0)} limit paths made safer in the "
                     f"refined representation{beside}, {len(nlp.get('steps', []))} front steps ({accepted} accepted); "
                     f"{spent:.2f} s, {spent / total:.0%} of the run")
    return lines


def _fine_lattice_lines(run: dict) -> list[str]:
    """What the refined lattice's paths (the paper's potential) added to the refinement, and their share of the
    run's time."""
    fine = (run.get("refinement") or {}).get("fine_lattice")
    if not fine:
        return []
    if fine.get("skipped"):
        return [f"refinement (refined lattice): not built, {fine['skipped']}"]
    total = max(sum(run.get("seconds", {}).values()), 1e-9)
    return [f"refinement (refined lattice): {fine['paths']} paths of the lattice refined {fine['factor']} x "
            f"{fine['factor']} ({fine['searches']} searches), {fine['members']} fitted at {fine['control_points']} "
            f"free points joined the descent; {fine['seconds']:.2f} s, {fine['seconds'] / total:.0%} of the run"]


@contextlib.contextmanager
def _pdf_text(front: Front, summary: list[str]):
    """matplotlib's settings for the report's text, for the duration of one report.

    PDF's own core fonts (Helvetica, Courier) are laid out from their metrics and nothing is embedded: the
    case_e report (186 front rows) takes 2.5 s with them, 5.4 s with embedded TrueType. They cover cp1252
    alone, so a report whose text needs another character (a scenario's description, say) embeds TrueType.
    matplotlib warns that the core fonts have no "normal" weight and uses their "medium": it is the same."""
    import matplotlib.pyplot as plt

    texts = [*summary, str(front.scenario.get("description") or ""), *front.names,
             *(f"{s.source} {s.homotopy}" for s in front.solutions)]
    try:
        "\n".join(texts).encode("cp1252")
        rc = {"font.size": 9, "pdf.use14corefonts": True}
    except UnicodeEncodeError:
        rc = {"font.size": 9, "pdf.fonttype": 42}
    font_log = logging.getLogger("matplotlib.font_manager")
    level = font_log.level
    font_log.setLevel(logging.ERROR)
    try:
        with plt.rc_context(rc):
            yield
    finally:
        font_log.setLevel(level)


def write_pipeline_report(front: Front, folder: str | Path) -> Path:
    """Build folder/report.pdf from `front`, the folder's front.json as read back (`front.read_front`);
    returns the report's path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.backends.backend_pdf import PdfPages

    folder = Path(folder)
    data = front_data(front)
    mdata = map_data(front)
    reps = representatives(data.values, data.senses)
    target = folder / "report.pdf"
    summary = summary_lines(front)
    with _pdf_text(front, summary), atomic_path(target) as tmp, PdfPages(tmp) as pdf:
        fig = plt.figure(figsize=(8.27, 11.69))
        fig.text(0.08, 0.94, f"hybridplan report: {front.scenario['name']}", fontsize=16, weight="bold")
        lines = [part for line in summary for part in textwrap.wrap(line, 95)]
        if front.scenario.get("description"):
            lines += [""] + textwrap.wrap(front.scenario["description"], 95)
        for k, line in enumerate(lines):
            fig.text(0.08, 0.9 - 0.022 * k, line, fontsize=8.5, family="monospace")
        pdf.savefig(fig)
        plt.close(fig)

        fig, ax = plt.subplots(figsize=(8.27, 7.5))
        draw_map(ax, mdata)
        ax.set_title(f"map and {mdata.field_label}")
        pdf.savefig(fig)
        plt.close(fig)

        named = representative_names(reps, front.names)
        for i, j in objective_pairs(len(front.names)):
            fig, ax = plt.subplots(figsize=(8.27, 6.5))
            draw_front(ax, data, (i, j))
            for name, k in named:
                ax.annotate(name, data.values[k, [i, j]], textcoords="offset points", xytext=(8, 8), fontsize=8,
                            arrowprops={"arrowstyle": "-", "color": "0.3"})
            what = "front in objective space" if len(front.names) == 2 else \
                f"front projected on {front.names[i]} and {front.names[j]}"
            ax.set_title(f"{what} (colour: homotopy class, marker: source)")
            pdf.savefig(fig)
            plt.close(fig)

        fig, axes = plt.subplots(1, 2, figsize=(11.69, 6.0))
        draw_map(axes[0], mdata, colorbar=False)
        draw_paths(axes[0], data)
        axes[0].set_title("the front's paths by homotopy class")
        draw_map(axes[1], mdata, colorbar=False)
        ctrl = {k: front.solutions[k].control_points for k in range(len(front.solutions))}
        order = np.argsort(front.values[:, 0], kind="stable")
        for (name, k), colour in zip(named, ("#E69F00", "#56B4E9", "#009E73", "#CC79A7", "#D55E00")):
            path = data.paths[k]
            axes[1].plot(path[:, 0], path[:, 1], color=colour, linewidth=1.8, label=name)
            c = ctrl[int(order[k])]
            axes[1].plot(c[:, 0], c[:, 1], color=colour, linestyle=":", marker="o", markersize=3, linewidth=0.8)
        axes[1].legend(fontsize=8, loc="upper left")
        axes[1].set_title(f"{', '.join(n for n, _ in named)} paths with their control polygons")
        fig.tight_layout()
        pdf.savefig(fig)
        plt.close(fig)

        fig, ax = plt.subplots(figsize=(8.27, 5.5))
        draw_convergence(ax, convergence_data(front))
        ax.set_title("convergence")
        fig.tight_layout()
        pdf.savefig(fig)
        plt.close(fig)

        header = ["#", *front.names, "feasible", "source", "class"]
        rows = [[str(k), f"{v[0]:.3f}", *(f"{x:.4f}" for x in v[1:]), "yes" if sol.feasible else "no", src, cls]
                for k, (v, src, cls, sol) in enumerate(zip(
                    data.values, data.sources, data.classes, [front.solutions[i] for i in order]))]
        # Aligned monospace text rather than matplotlib's table, which takes seconds for a 200-row front.
        widths = [max(len(r[c]) for r in [header, *rows]) for c in range(len(header))]
        lines = ["  ".join(cell.rjust(w) for cell, w in zip(r, widths)) for r in [header, *rows]]
        for start in range(0, max(len(rows), 1), ROWS_PER_TABLE_PAGE):
            fig = plt.figure(figsize=(8.27, 11.69))
            chunk = lines[1 + start:1 + start + ROWS_PER_TABLE_PAGE]
            fig.text(0.5, 0.95, f"the front, rows {start} .. {start + max(len(chunk), 1) - 1} of {len(rows)}",
                     ha="center", fontsize=11)
            fig.text(0.08, 0.92, "\n".join([lines[0], "-" * len(lines[0]), *chunk]), family="monospace",
                     fontsize=8, va="top", linespacing=1.5)
            pdf.savefig(fig)
            plt.close(fig)
    return target
