"""hybridplan: multi-objective path planning with spline paths, NSGA-II, OMPL seeding and CasADi refinement.

The public Python API is the names in `__all__` (hybridplan/api.py has an example). They are loaded on
first use, so that `import hybridplan` (and the command line's argument parsing) loads no numerical code.
"""

from hybridplan._version import __version__ as __version__  # (re-exported)

__all__ = ["Front", "PipelineOptions", "Planner", "Scenario", "load_scenario", "map_task", "plan", "replan",
           "scenario_from_array", "write_front_files"]


def __getattr__(name: str):
    if name in __all__:
        from hybridplan import api

        return getattr(api, name)
    raise AttributeError(f"module 'hybridplan' has no attribute {name!r}")
