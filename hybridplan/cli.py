"""The `hybridplan` command: one thin function per verb (CONTRACT section 4).

Exit status: 0 done; 2 bad input, with one line on stderr naming what and where; 3 planned, but no
feasible path found (the files are written); 1 an internal error; 130 interrupted.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hybridplan._version import __version__
from hybridplan.errors import InputError, interrupted

NO_FEASIBLE_PATH = 3  # exit status: planned and wrote the files, but no path on the front is feasible
_PLANNERS = ("rrt", "rrtconnect", "prm", "rrtstar")
# pipeline.SEEDERS, spelled out so that parsing the command line loads no numerical code (tested equal)
SEED_WITH = ("random", "lattice", *_PLANNERS, *(f"{p}-only" for p in _PLANNERS))


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error as one InputError line instead of usage text."""

    def error(self, message: str):  # type: ignore[override]
        raise InputError(f"{self.prog}: {message} (see '{self.prog} --help')")


def _whole_number(minimum: int):
    """An argparse type: a whole number of at least `minimum`."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{text!r} must be at least {minimum}")
        return value

    return parse


_positive_int = _whole_number(1)
_seed = _whole_number(0)
_pop_size = _whole_number(4)  # NSGA-II needs a few individuals to select and mate


def _writable_folder(folder: Path, flag: str = "--out") -> Path:
    """Create the output folder now and check it can be written, before any work is done."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / ".hybridplan-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise InputError(f"{flag} {folder}: cannot write there ({e.strerror or e})") from None
    return folder


def _point(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not X,Y (two numbers and a comma)") from None
    return x, y


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be above 0")
    return value


def _non_negative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number of at least 0")
    return value


def _fraction(text: str) -> float:
    value = _positive_float(text)
    if value > 1:
        raise argparse.ArgumentTypeError(f"{text!r} must be at most 1")
    return value


def _refine_select(text: str) -> str:
    if text in ("knee,extremes", "extremes,knee", "all") or (text.isdigit() and int(text) >= 1):
        return "knee,extremes" if text == "extremes,knee" else text
    raise argparse.ArgumentTypeError(f"{text!r}: allowed knee,extremes, all, or a whole number >= 1")


def cmd_list(args: argparse.Namespace) -> int:
    from hybridplan.io.builtins import builtin_names

    for name in builtin_names():
        print(name)
    return 0


def cmd_pipeline(args: argparse.Namespace) -> int:
    from hybridplan.api import write_front_files
    from hybridplan.pipeline import pipeline_options, run_pipeline
    from hybridplan.refine.options import RefineOptions
    from hybridplan.seeding.stage import SeedOptions

    given = {k: v for k, v in (("seed_with", args.seed_with), ("refine", args.refine)) if v is not None}
    scenario = _pipeline_scenario(args)
    if args.radius is not None:
        from hybridplan.io.scenario import with_radius

        scenario = with_radius(scenario, args.radius)
    if args.turning_radius is not None:
        from hybridplan.io.scenario import with_turning_radius

        scenario = with_turning_radius(scenario, args.turning_radius)
    seeding = SeedOptions(classes=args.seed_classes, iterations=args.seed_iterations, seconds=args.seed_time,
                          fraction=args.seed_fraction, lattice_members=args.lattice_members)
    refinement = RefineOptions(method=args.refine_method, select=args.refine_select, seconds=args.refine_time,
                               verbose=args.verbose)
    options = pipeline_options(args.pipeline, seed=args.seed, pop_size=args.pop_size, generations=args.generations,
                               seeding=seeding, refinement=refinement, quiet=args.quiet, **given)
    out = _writable_folder(Path(args.out) if args.out else Path("reports") / scenario.name)
    front = run_pipeline(scenario, options)
    write_front_files(front, out, args.report, quiet=args.quiet)
    feasible = sum(s.feasible for s in front.solutions)
    if not args.quiet:
        values = front.values
        ranges = ", ".join(f"{n} {values[:, k].min():.3f}..{values[:, k].max():.3f}" for k, n in enumerate(front.names))
        print(f"{scenario.name}: {len(front.solutions)} front solutions ({feasible} feasible), {ranges}")
        print(f"homotopy classes on the front: {', '.join(front.run['homotopy_classes_on_front'])}")
        written = ["front.json", "front.csv", "front.png", "front.html"] + (["report.pdf"] if args.report else [])
        print("wrote " + ", ".join(str(out / name) for name in written))
    if not feasible:  # a distinct outcome, said even with --quiet: scripts tell "planned" from "found nothing"
        least = min(s.crossings for s in front.solutions)
        print(f"hybridplan: no feasible path found for {scenario.name} (the least infeasible path crosses {least} "
              f"obstacle cell(s)); the files hold those paths. Try the hybrid seeding (no --seed-with), more "
              "--generations, or more control points", file=sys.stderr)
        return NO_FEASIBLE_PATH
    return 0


def _pipeline_scenario(args: argparse.Namespace):
    """The scenario of `hybridplan pipeline`: a built-in name or TOML file, or a map file with its task
    on the command line."""
    from hybridplan.io.scenario_file import MAP_SUFFIXES, load_scenario, map_task

    task_flags = [f for f, v in (("--start", args.start), ("--goal", args.goal), ("--scen", args.scen),
                                 ("--query", args.query)) if v is not None]
    if Path(args.scenario).suffix.lower() in MAP_SUFFIXES:
        if args.scen is not None and (args.start is not None or args.goal is not None):
            raise InputError("--scen and --start/--goal both give the task; keep one")
        return map_task(args.scenario, args.start, args.goal, args.frame, args.scen, args.query)
    if task_flags:
        raise InputError(f"{task_flags[0]}: is for a map file as the task; {args.scenario} holds its own [task]")
    return load_scenario(args.scenario)


def cmd_report(args: argparse.Namespace) -> int:
    folder = Path(args.folder)
    _check_report_folder(folder)
    if (folder / "summary.json").exists():
        from hybridplan.report.ablation_report import write_ablation_report
        from hybridplan.report.explorer import write_ablation_html

        try:
            print(f"wrote {write_ablation_html(folder)}")
            print(f"wrote {write_ablation_report(folder)}")
        except (ValueError, KeyError, TypeError, OSError) as e:
            raise InputError(f"{folder}: summary.json or a run's front.json is not readable "
                             f"({type(e).__name__}: {e})") from None
    elif (folder / "front.json").exists():
        from hybridplan.front import read_front
        from hybridplan.report.explorer import write_front_html
        from hybridplan.report.pipeline_report import write_pipeline_report

        front = read_front(folder / "front.json")
        print(f"wrote {write_front_html(front, folder)}")
        print(f"wrote {write_pipeline_report(front, folder)}")
    else:
        raise InputError(f"{folder}: nothing to report (no front.json or summary.json here)")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from hybridplan.front import read_front
    from hybridplan.io.export import cells_note, check_export, export_run

    folder = Path(args.folder)
    if (folder / "front.json").is_file():
        _writable_folder(folder, "export")
    check_export(folder, args.format, args.spacing)
    front = read_front(folder / "front.json")
    print(f"wrote {export_run(folder, front, args.format, args.spacing)}")
    _say_cells(cells_note(front))
    return 0


def _say_cells(note: str | None) -> None:
    if note:
        print(f"hybridplan: {note}", file=sys.stderr)


def cmd_pick(args: argparse.Namespace) -> int:
    from hybridplan.front import read_front
    from hybridplan.pick import describe, parse_bound, pick

    folder = Path(args.folder)
    if not (folder / "front.json").is_file():
        raise InputError(f"{folder}: not a run folder (no front.json)")
    front = read_front(folder / "front.json")
    bounds = [parse_bound(text, True) for text in args.max] + [parse_bound(text, False) for text in args.min]
    rule = next(r for r in ("knee", "shortest", "safest", "weights") if getattr(args, r) not in (None, False))
    k = pick(front, rule, args.weights, bounds)
    print(describe(front, k))
    if args.export:
        from hybridplan.io.export import cells_note, export_solution

        _writable_folder(folder, "pick")
        print(f"wrote {export_solution(folder, front, k, args.export, args.spacing)}")
        _say_cells(cells_note(front))
    return 0


def cmd_replan(args: argparse.Namespace) -> int:
    from hybridplan.api import write_front_files
    from hybridplan.replanning import ReplanOptions, replan_folder

    folder = Path(args.folder)
    out = _writable_folder(Path(args.out) if args.out else folder.with_name(folder.name + "-replan"))
    options = ReplanOptions(generations=args.generations, seed=args.seed, refine=args.refine, quiet=args.quiet)
    front = replan_folder(folder, args.map_file, args.obstacles_file, args.start, args.goal, options)
    write_front_files(front, out, args.report, quiet=args.quiet)
    feasible = sum(s.feasible for s in front.solutions)
    if not args.quiet:
        counts = front.run["replan"]["members"]
        replanned = front.run["replan"]
        print(f"{front.scenario['name']}: {len(front.solutions)} front solutions ({feasible} feasible); of the "
              f"previous {replanned['previous']['members']}, {counts['kept']} still feasible, {counts['broken']} "
              "broken; classes: " + ", ".join(f"{h} {what}" for h, what in replanned["classes"].items()))
        print(f"wrote {out}")
    if not feasible:
        least = min(s.crossings for s in front.solutions)
        print(f"hybridplan: no feasible path found on the changed map (the least infeasible path crosses {least} "
              "obstacle cell(s)); try more --generations, or a fresh pipeline run", file=sys.stderr)
        return NO_FEASIBLE_PATH
    return 0


def _weights(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not W,W[,W] (numbers and commas)") from None


def _check_report_folder(folder: Path) -> None:
    if (folder / "summary.json").exists() or (folder / "front.json").exists():
        _writable_folder(folder, "report")


def cmd_warm_up(args: argparse.Namespace) -> int:
    from hybridplan.warmup import warm_up

    return warm_up(main, quiet=args.quiet)


def cmd_ablation(args: argparse.Namespace) -> int:
    import json
    import os

    from hybridplan.io.atomic import write_text_atomic
    from hybridplan.io.budget import check_fits
    from hybridplan.io.scenario_file import load_scenario
    from hybridplan.pipeline import check_monotone_route, largest_control_points, with_reference
    from hybridplan.seeding.lattice_seeds import lattice_plans
    from hybridplan.study.ablation import AblationOptions, parse_arms, run_ablation
    from hybridplan.study.stats import summarise

    scenario = load_scenario(args.scenario)  # bad input fails here, before any worker starts
    arms = parse_arms(args.arms)
    lattice = lattice_plans(scenario)
    check_monotone_route(scenario, lattice)
    # the reference point every run uses (each derives it from this same lattice when the scenario has none)
    scenario = with_reference(scenario, lattice)

    jobs = args.jobs or os.cpu_count() or 1
    check_fits(scenario.source, scenario.width * scenario.height, largest_control_points(scenario),
               args.pop_size or scenario.pop_size, copies=min(jobs, args.runs * len(arms)))
    out = _writable_folder(Path(args.out) if args.out else Path("reports") / f"{scenario.name}-ablation")
    options = AblationOptions(arms=tuple(arms), runs=args.runs, seed=args.seed, pop_size=args.pop_size,
                              generations=args.generations, jobs=jobs,
                              executor=args.executor, scheduler=args.scheduler, force=args.force, quiet=args.quiet)
    store = run_ablation(args.scenario, out, options)
    failed = [f"{r['arm']} #{r['k']}" for r in store.runs() if r["status"] == "failed"]
    store.close()
    summary = summarise(out, [a.name for a in arms], scenario)
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=1) + "\n")
    from hybridplan.report.explorer import write_ablation_html

    write_ablation_html(out)
    written = ["runs.sqlite", "runs/", "summary.json", "ablation.html"]
    if args.report:
        from hybridplan.report.ablation_report import write_ablation_report

        write_ablation_report(out)
        written.append("report.pdf")
    if not args.quiet:
        for arm in arms:
            entry = summary["arms"][arm.name]
            hv = entry["final_hypervolume"]
            print(f"{arm.name}: median final hypervolume {hv['median']:.4g} (IQR {hv['iqr']:.3g}), "
                  f"success {entry['success_rate']:.0%}"
                  + (f", p = {entry['vs_first']['mann_whitney_p']:.3g}, A12 = {entry['vs_first']['a12']:.2f} "
                     f"vs {arms[0].name}" if "vs_first" in entry else "")
                  + (f"; paired (run k against run k): Wilcoxon p = {entry['vs_first']['wilcoxon_p']:.3g}, "
                     f"better in {entry['vs_first']['larger_in']} of {entry['vs_first']['pairs']}"
                     if entry.get("vs_first", {}).get("pairs") else ""))
        print("wrote " + ", ".join(str(out / name) for name in written))
    if failed:
        print(f"hybridplan ablation: {len(failed)} run(s) failed ({', '.join(failed)}) and are stored as failed; "
              "the summary holds the rest, and the same command computes the failed ones again", file=sys.stderr)
        return 1
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="hybridplan", description="Multi-objective path planning: length against safety.")
    parser.add_argument("--version", action="version", version=f"hybridplan {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("list", help="built-in scenarios, one a line")
    p.set_defaults(func=cmd_list)

    p = sub.add_parser("export", help="a run's paths in map-frame metres: nav_msgs/Path YAML or CSV")
    p.add_argument("folder", help="a pipeline output folder or an ablation's runs/<arm>/<k>")
    p.add_argument("--format", choices=["nav_path", "csv"], required=True)
    p.add_argument("--spacing", type=_positive_float, default=None, metavar="METRES",
                   help="metres between poses along each path (default: the map's resolution)")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("pick", help="one solution of a front by a decision rule, and optionally its path in metres")
    p.add_argument("folder", help="a pipeline output folder or an ablation's runs/<arm>/<k>")
    rule = p.add_mutually_exclusive_group(required=True)
    rule.add_argument("--knee", action="store_true", help="the knee of the front (as the report marks it)")
    rule.add_argument("--shortest", action="store_true")
    rule.add_argument("--safest", action="store_true", help="the best in the first safety measure")
    rule.add_argument("--weights", type=_weights, metavar="W,W[,W]",
                      help="pymoo's pseudo-weights, one per objective (length first)")
    p.add_argument("--max", action="append", default=[], metavar="OBJ=V", help="only solutions with OBJ <= V")
    p.add_argument("--min", action="append", default=[], metavar="OBJ=V", help="only solutions with OBJ >= V")
    p.add_argument("--export", choices=["nav_path", "csv"],
                   help="write the chosen path in map-frame metres: DIR/pick.yaml or DIR/pick.csv")
    p.add_argument("--spacing", type=_positive_float, default=None, metavar="METRES",
                   help="metres between poses, as for export")
    p.set_defaults(func=cmd_pick)

    p = sub.add_parser("replan", help="a front repaired from a previous run's after the map changed")
    p.add_argument("folder", help="the previous run's folder (front.json)")
    change = p.add_mutually_exclusive_group(required=True)
    change.add_argument("--map", dest="map_file", metavar="FILE", help="the new map: same size and frame")
    change.add_argument("--add-obstacles", dest="obstacles_file", metavar="FILE",
                        help="a TOML file: cells = [[x, y], ...] and/or [[obstacles]] shapes; frame = \"map\" "
                        "for metres")
    p.add_argument("--start", metavar="X,Y", help="a new start (a robot that has driven part of the way)")
    p.add_argument("--goal", metavar="X,Y", help="a new goal")
    p.add_argument("--generations", type=_positive_int, default=None,
                   help="NSGA-II generations (default: 0.04 x the full run's, up to 0.3 x as the change "
                        "leaves the kept paths short of the new front; at least 20)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--no-refine", dest="refine", action="store_false", help="skip refining the new members")
    p.add_argument("--out", default=None, help="output folder (default: DIR-replan beside DIR)")
    p.add_argument("--no-report", dest="report", action="store_false")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_replan)

    p = sub.add_parser("pipeline", help="plan one front: seed -> NSGA-II -> refine -> front files")
    p.add_argument("scenario", help="a built-in name (see 'hybridplan list'), a scenario .toml file, or a map "
                   "file (.map, .yaml, .pgm, .png, .txt) with --start/--goal or --scen")
    p.add_argument("--start", type=_point, help="X,Y: the start, for a map file as the task")
    p.add_argument("--goal", type=_point, help="X,Y: the goal, for a map file as the task")
    p.add_argument("--frame", choices=["cells", "map"], default="cells",
                   help="units of --start and --goal: cells, or metres in the map frame")
    p.add_argument("--scen", help="a Moving AI .scen file: the task from its line --query (a map file as the task)")
    p.add_argument("--query", type=_whole_number(0), help="the .scen query (0 = the first after the version line)")
    p.add_argument("--radius", type=_non_negative_float, metavar="R",
                   help="the vehicle's radius: every feasible path keeps R from obstacles and the map's edge; "
                        "cells, or metres for a map with a resolution (default: the scenario's [vehicle] radius, 0)")
    p.add_argument("--turning-radius", type=_non_negative_float, metavar="r",
                   help="the tightest turn a path may make: cells, or metres for a map with a resolution; 0 = no "
                        "bound (default: the scenario's [vehicle] min_turning_radius, else max(R, 0.5 cell); none "
                        "with --pipeline paper)")
    p.add_argument("--pipeline", help="a named configuration from pipelines/ (paper, hybrid)")
    p.add_argument("--seed-with", choices=SEED_WITH, default=None,
                   help="random; lattice (Pareto grid paths alone); an OMPL planner with the lattice (rrt, ...); "
                        "an OMPL planner alone (rrt-only, ...)")
    p.add_argument("--refine", dest="refine", action="store_true", default=None,
                   help="refine the front (the default, but for --pipeline paper)")
    p.add_argument("--no-refine", dest="refine", action="store_false")
    p.add_argument("--refine-method", choices=["descent", "nlp"], default="descent",  # refine.REFINE_METHODS
                   help="descent: every member on the exact objectives (default); nlp: CasADi/IPOPT "
                        "epsilon-constraint steps for the --refine-select members")
    p.add_argument("--refine-select", type=_refine_select, default="knee,extremes",
                   help="with --refine-method nlp, the members to refine: knee,extremes (default), all, or a "
                        "number spread along the front")
    p.add_argument("--refine-time", type=_positive_float, default=30.0, metavar="S",
                   help="a guard: the refinement stage stops after S seconds (default 30); the same seed "
                        "gives the same front unless it is hit")
    p.add_argument("--verbose", action="store_true", help="show IPOPT's own output")
    p.add_argument("--seed", type=_seed, default=1)
    p.add_argument("--seed-classes", type=_positive_int, default=8, metavar="K",
                   help="seeding stops after K distinct homotopy classes (default 8)")
    p.add_argument("--seed-iterations", type=_positive_int, default=1_000_000, metavar="N",
                   help="or after N of OMPL's planner iterations over all plans (default 1000000; each plan "
                        "at most 250000)")
    p.add_argument("--seed-time", type=_positive_float, default=60.0, metavar="S",
                   help="a guard: planning stops after S seconds (default 60); stopped by it, the same seed "
                        "may not repeat (front.json run.seeding.stopped_by says)")
    p.add_argument("--lattice-members", type=_positive_int, default=None, metavar="K",
                   help="lattice front members fitted as seeds, spread along the front (default: as many as "
                        "the free control points, 8 to 24)")
    p.add_argument("--seed-fraction", type=_fraction, default=0.5, metavar="F",
                   help="share of the initial population made from seeds and their perturbed copies (default 0.5)")
    p.add_argument("--pop-size", type=_pop_size)
    p.add_argument("--generations", type=_positive_int)
    p.add_argument("--out", help="output folder (default reports/<scenario>/)")
    p.add_argument("--report", dest="report", action="store_true", default=True)
    p.add_argument("--no-report", dest="report", action="store_false")
    p.add_argument("--quiet", action="store_true", help="no progress and no summary")
    p.set_defaults(func=cmd_pipeline)

    p = sub.add_parser("report", help="(re)build DIR/report.pdf from the files in a pipeline folder")
    p.add_argument("folder")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("ablation", help="arms x runs of the pipeline, stored in SQLite, with statistics")
    p.add_argument("scenario")
    p.add_argument("--arms", required=True, help="comma-separated: random, rrt, rrtconnect, prm, rrtstar, "
                                                 "each with optional +refine")
    p.add_argument("--runs", type=_positive_int, required=True)
    p.add_argument("--jobs", type=_positive_int, default=None, help="worker processes (default: the cores)")
    p.add_argument("--seed", type=_seed, default=1, help="run k of every arm uses seed + k")
    p.add_argument("--pop-size", type=_pop_size)
    p.add_argument("--generations", type=_positive_int)
    p.add_argument("--out", help="output folder (default reports/<scenario>-ablation/)")
    p.add_argument("--executor", choices=["local", "dask"], default="local")
    p.add_argument("--scheduler", help="address of a dask.distributed scheduler (default: a LocalCluster)")
    p.add_argument("--force", action="store_true", help="discard an existing ablation with other options")
    p.add_argument("--report", dest="report", action="store_true", default=True)
    p.add_argument("--no-report", dest="report", action="store_false")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_ablation)

    p = sub.add_parser("warm-up", help="compile the numerical kernels once, after installing (about a minute)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_warm_up)
    return parser


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        from hybridplan.model.threads import thread_count

        thread_count()  # a bad HYBRIDPLAN_THREADS is refused before any work
        return args.func(args)
    except InputError as e:
        print(f"hybridplan: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hybridplan: interrupted", file=sys.stderr)
        return 130
    except SystemError as e:  # a Ctrl-C that landed inside numba code comes back wrapped in one
        if not interrupted(e):
            raise
        print("hybridplan: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
