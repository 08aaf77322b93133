"""The 384 x 384 ROS map (turtlebot3 SLAM map) end to end at the default budget (100 x 500, rrt
seeding): wall time per stage and peak memory.

    python benchmarks/ros_map.py [--out benchmarks/results]

Start and goal are the free cells of the largest free region nearest its lower-left and upper-right
corners (unknown cells are obstacles, the default).
"""

from __future__ import annotations

import argparse
import json
import resource
import time
from pathlib import Path

import numpy as np
from scipy import ndimage

from hybridplan.io.maps import load_map
from hybridplan.io.scenario_file import scenario_from_dict
from hybridplan.pipeline import PipelineOptions, run_pipeline

MAP = Path(__file__).resolve().parents[1] / "tests" / "data" / "ros" / "turtlebot3" / "map.yaml"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=str(Path(__file__).parent / "results"))
    args = ap.parse_args()
    t0 = time.perf_counter()
    occ = load_map(MAP).occupancy
    labels, count = ndimage.label(~occ)
    sizes = ndimage.sum(np.ones_like(labels), labels, index=np.arange(1, count + 1))
    jj, ii = np.nonzero(labels == 1 + int(np.argmax(sizes)))
    s, g = np.argmin(ii + jj), np.argmax(ii + jj)
    data = {"name": "turtlebot3", "map": {"file": str(MAP)},
            "task": {"start": [ii[s] + 0.5, jj[s] + 0.5], "goal": [ii[g] + 0.5, jj[g] + 0.5]},
            "representation": {"kind": "bspline", "control_points": 8, "monotone": False}}
    scen = scenario_from_dict(data, str(MAP), MAP.parent)
    load_seconds = time.perf_counter() - t0
    front = run_pipeline(scen, PipelineOptions(seed_with="rrt", seed=1, refine=False))
    wall = time.perf_counter() - t0
    peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    result = {"map": "384x384 turtlebot3", "start": data["task"]["start"], "goal": data["task"]["goal"],
              "pop_size": scen.pop_size, "generations": scen.generations, "load_seconds": load_seconds,
              "wall_seconds": wall, "stages": front.run["seconds"], "peak_rss_mib": peak_mib,
              "front": len(front.solutions), "feasible": sum(x.feasible for x in front.solutions),
              "length": [float(front.values[:, 0].min()), float(front.values[:, 0].max())],
              "classes": front.run["homotopy_classes_on_front"]}
    print(json.dumps(result))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "ros_map.json").write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
