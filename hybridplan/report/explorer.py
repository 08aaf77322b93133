"""front.html and ablation.html: interactive pages that open offline in any browser.

Each page is one file: plotly.js (from the plotly package, inlined), the data as JSON, and the page's
own script (explorer.js, inlined too). Nothing is fetched, so a page mailed to a colleague still works.
The data half (`explorer_data`, `ablation_page_data`) is plain JSON built from a folder's files alone,
as the PDF reports are (but for a front's paths: `RoundedPoints`, which the page holds as arrays); the
browser tests compare what the page draws against it and against front.json.
"""

from __future__ import annotations

import base64
import io
import json
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hybridplan.io.atomic import write_text_atomic
from hybridplan.io.export import cells_note, pose_fields, poses
from hybridplan.model.metrics import natural_hypervolume, representatives
from hybridplan.report.figures import block_reduced, class_colours, map_data

if TYPE_CHECKING:  # fronts are read and written above the reports (front.py) and handed in; annotations only
    from hybridplan.front import Front

MAX_IMAGE_SIDE = 2048  # pixels: a 4096 x 4096 map is drawn at half resolution (obstacles kept: any in a block)
MIN_IMAGE_SIDE = 512  # pixels: small maps are scaled up by whole cells, so the browser's smoothing cannot blur them
EXPORT_BUDGET = 30_000_000  # bytes of pose text: above it, the page offers `hybridplan pick --export` instead
FIELD_STRENGTH = 0.5  # how far the safety field's colours are drawn from white: a faint layer under the paths
DIGITS_CELLS, DIGITS_METRES = 4, 6  # the drawn vertices' rounding: front.json's "path" and "path_map"


@dataclass(frozen=True)
class RoundedPoints:
    """Points (M, 2) that the page holds rounded to `digits` decimals: the JSON value of
    `np.round(points, digits).tolist()`, written by `points_json` (a front's 10^5-10^6 coordinates made into
    Python floats for the json module took a third of front.html's time)."""

    points: np.ndarray
    digits: int

    def tolist(self) -> list:
        return np.round(self.points, self.digits).tolist()


def _plotly_js() -> str:
    from plotly.offline import get_plotlyjs

    return get_plotlyjs()


def _page_js() -> str:
    return resources.files("hybridplan.report").joinpath("explorer.js").read_text()


def _map_png(occupancy: np.ndarray, field: np.ndarray, view: tuple[float, float, float, float]) -> tuple[str, int]:
    """The shown part of the map as a PNG data URI (obstacles black over the faint field), and the
    number of cells per pixel side it was reduced by (1 = every cell a block of pixels). The map is
    reduced before it is coloured, so a 4096 x 4096 map costs a 2048 x 2048 image's memory."""
    from matplotlib import colormaps
    from PIL import Image

    x0, x1, y0, y1 = (int(round(v)) for v in view)
    occ = occupancy[y0:y1, x0:x1]
    values = np.where(occ, np.nan, field[y0:y1, x0:x1]).astype(np.float32)
    reduce = max(1, math.ceil(max(occ.shape) / MAX_IMAGE_SIDE))
    occ, values = block_reduced(occ, values, reduce)
    finite = np.isfinite(values)
    lo, hi = (float(values[finite].min()), float(values[finite].max())) if finite.any() else (0.0, 1.0)
    scaled = np.where(finite, (values - lo) / (hi - lo if hi > lo else 1.0), 0.0)
    colours = colormaps["YlOrRd"](scaled, bytes=True)[..., :3].astype(np.float32)
    pixels = (255.0 - FIELD_STRENGTH * (255.0 - colours)).round().astype(np.uint8)
    pixels[occ] = 0
    pixels = pixels[::-1]  # row 0 of the map is its bottom; of a PNG, its top
    grow = max(1, MIN_IMAGE_SIDE // max(pixels.shape[:2]))
    if grow > 1:
        pixels = pixels.repeat(grow, axis=0).repeat(grow, axis=1)
    buffer = io.BytesIO()
    # zlib's default level: `optimize` (every level tried) took 1 s on a 2048 x 2048 map for a few % of size
    Image.fromarray(np.ascontiguousarray(pixels), "RGB").save(buffer, format="PNG")
    return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode("ascii"), reduce


def _kind(source: str) -> str:
    return source.split(":")[0]


def explorer_data(front: Front) -> dict:
    """What front.html draws, in front order (point k is solution k of front.json): the map image and its
    extent, each path's drawn vertices (map-frame metres where the map has a resolution and an unrotated
    origin, else cells), the objectives and the details panel's values, the representatives, and per
    solution the poses `hybridplan export` writes (None above EXPORT_BUDGET)."""
    scen = front.scenario
    shown = map_data(front)
    metres = shown.frame  # None: drawn in cells
    values = front.values
    image, reduce = _map_png(shown.occupancy, shown.field, shown.view)
    x0, x1, y0, y1 = shown.view

    def display(points: np.ndarray) -> RoundedPoints:
        if metres is None:
            return RoundedPoints(points, DIGITS_CELLS)
        return RoundedPoints(metres.to_map(points), DIGITS_METRES)

    (ex0, ey0), (ex1, ey1) = display(np.array([[x0, y0], [x1, y1]])).tolist()
    classes = [s.homotopy or "?" for s in front.solutions]
    colours = class_colours(classes)
    reps = representatives(values, front.senses) if len(values) else None
    data = {
        "title": scen.get("name", "front"),
        "units": "m" if metres is not None else "cells",
        "names": list(front.names), "senses": list(front.senses),
        "image": {"source": image, "x0": ex0, "x1": ex1, "y0": ey0, "y1": ey1, "cells_per_pixel": reduce},
        "field_label": shown.field_label,
        "start": display(np.array([shown.start])).tolist()[0],
        "goal": display(np.array([shown.goal])).tolist()[0],
        "classes": sorted(colours, key=lambda h: (len(h), h)), "class_colours": colours,
        "representatives": ({"shortest": reps.shortest, "knee": reps.knee, "safest": reps.safest}
                            if reps else {}),
        "solutions": [{
            "objectives": [float(v) for v in values[k]],
            "class": classes[k], "source": s.source, "kind": _kind(s.source), "feasible": bool(s.feasible),
            "crossings": int(s.crossings),
            "clearance": s.clearance,
            "clearance_m": (s.clearance * scen["map_frame"]["resolution"]
                            if s.clearance is not None and "map_frame" in scen else None),
            "max_curvature": s.max_curvature,
            "path": display(s.path),
        } for k, s in enumerate(front.solutions)],
        "exports": _exports(front),
        "export_note": "",
    }
    if data["exports"] is None:
        data["export_note"] = "too many poses to embed here: use hybridplan pick DIR --export nav_path|csv"
    elif "map_frame" not in scen:
        data["export_note"] = cells_note(front)
    return data


def _exports(front: Front) -> list | None:
    """Per solution, the fields of each pose `hybridplan export` writes (x, y, yaw, quaternion z, w), so the
    page builds the same YAML and CSV for the selected path; None above EXPORT_BUDGET."""
    if not front.solutions:
        return None
    # export's poses are a cell apart (the map's resolution) along the path: counted before they are made
    count = sum(float(np.linalg.norm(np.diff(s.path, axis=0), axis=1).sum()) + 2 for s in front.solutions)
    if count * 60 > EXPORT_BUDGET:  # about 60 bytes of JSON per pose
        return None
    sampled = poses(front, None)
    return [pose_fields(points, yaw) for points, yaw in sampled]


def _payload(data: dict) -> str:
    """`data` as compact JSON, the "path" of each of its "solutions" (RoundedPoints) written by points_json.
    "</" cannot end the JSON's script element early: JSON allows "<\\/" for "</"."""
    from hybridplan.io.jsonpoints import points_json  # (numba: when a page is written, not when this is imported)

    def compact(value) -> str:
        return json.dumps(value, separators=(",", ":"))

    def solution(sol: dict) -> str:
        path = sol["path"]
        fields = [f"{compact(k)}:{compact(v)}" for k, v in sol.items() if k != "path"]
        fields.append(f'"path":{points_json(path.points, path.digits).replace(", ", ",")}')
        return "{" + ",".join(fields) + "}"

    fields = [f'"solutions":[{",".join(solution(sol) for sol in v)}]' if k == "solutions"
              else f"{compact(k)}:{compact(v)}" for k, v in data.items()]
    return ("{" + ",".join(fields) + "}").replace("</", "<\\/")


def _page(kind: str, title: str, data: dict) -> str:
    payload = _payload(data)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>{title}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 0.6em 1em; color: #222; }}
h1 {{ font-size: 1.15em; margin: 0.2em 0 0.4em; }}
#layout {{ display: flex; gap: 1em; align-items: flex-start; }}
#map {{ flex: 1.2; min-width: 420px; height: 640px; }}
#side {{ flex: 1; min-width: 380px; }}
#front {{ height: 420px; }}
#details table {{ border-collapse: collapse; font-size: 0.9em; }}
#details td {{ padding: 1px 8px 1px 0; }}
.controls {{ font-size: 0.85em; margin: 0.4em 0; }}
.controls label {{ margin-right: 0.8em; white-space: nowrap; }}
.range-row {{ display: grid; grid-template-columns: 7em 1fr 1fr; gap: 0.4em; align-items: center; }}
.swatch {{ display: inline-block; width: 0.8em; height: 0.8em; vertical-align: middle; margin-right: 2px; }}
button {{ margin-right: 0.5em; }}
</style>
<script>{_plotly_js()}</script>
</head><body data-page="{kind}">
<script type="application/json" id="page-data">{payload}</script>
<div id="app"></div>
<script>{_page_js()}</script>
</body></html>
"""


def write_front_html(front: Front, folder: str | Path) -> Path:
    """DIR/front.html of a pipeline folder, from `front`, its front.json as read back (`front.read_front`),
    alone (written atomically)."""
    folder = Path(folder)
    data = explorer_data(front)
    target = folder / "front.html"
    write_text_atomic(target, _page("front", f"hybridplan: {data['title']}", data))
    return target


def ablation_page_data(folder: Path) -> dict:
    """What ablation.html draws: per arm, each run's feasible front (natural units) with its seed and its
    hypervolume at the study's reference point, and the arm's median attainment surface (first two
    objectives, as on the PDF's attainment page)."""
    from hybridplan.report.ablation_report import ablation_data, arm_colours, attainment_data

    data = ablation_data(folder)
    surfaces, exact = attainment_data(data)
    names = data.get("names", ["length", "safety"])
    senses = data.get("senses", ["min"] * len(names))
    arms = list(data["arms"])
    runs = {}
    for arm in arms:
        runs[arm] = []
        paths = sorted((folder / "runs" / arm).glob("*/front.json"), key=lambda p: int(p.parent.name))
        for path, values in zip(paths, data["fronts"][arm]):
            run = json.loads(path.read_text())["run"]
            runs[arm].append({"run": int(path.parent.name), "seed": run.get("seed"),
                              "hypervolume": natural_hypervolume(values, senses, data["reference_point"]),
                              "values": values[:, :2].tolist()})
    return {"title": f"ablation: {data.get('scenario', folder.name)}", "names": names[:2], "senses": senses[:2],
            "reference_point": data["reference_point"], "arms": arms, "colours": arm_colours(arms),
            "surfaces": {arm: surfaces[arm].tolist() for arm in arms}, "runs": runs,
            "exact_front": exact[:, :2].tolist() if exact is not None else None}


def write_ablation_html(folder: str | Path) -> Path:
    folder = Path(folder)
    data = ablation_page_data(folder)
    target = folder / "ablation.html"
    write_text_atomic(target, _page("ablation", f"hybridplan {data['title']}", data))
    return target

