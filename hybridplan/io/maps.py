"""Map readers: ASCII rows and .txt, Moving AI .map, ROS map_server .yaml + image, bare PGM/PNG.

Every reader returns an occupancy array `occ (H, W)` of bools indexed `occ[j, i]`, with i the column
from the left and j the row from the BOTTOM (CONTRACT section 1). Files list their top row first, so
every reader flips once, here, and nowhere else.
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hybridplan.errors import InputError
from hybridplan.io.budget import check_fits

ASCII_OBSTACLE = "@#"
ASCII_FREE = "."
MOVINGAI_FREE = ".GS"
MOVINGAI_OBSTACLE = "@OTW"


@dataclass(frozen=True)
class MapData:
    """A loaded map: occupancy plus what the file said about the world frame."""

    occupancy: np.ndarray  # (H, W) bool, occ[j, i], j from the bottom
    source: str  # file name or "inline rows"
    resolution: float | None = None  # metres per cell (ROS maps)
    origin: tuple[float, float, float] | None = None  # world pose of the lower-left cell (ROS maps)


def rows_to_occupancy(rows: list[str], where: str, obstacle: str = ASCII_OBSTACLE,
                      free: str = ASCII_FREE) -> np.ndarray:
    """Turn text rows (top row first) into `occ (H, W)`; `where` names the source in errors."""
    if not rows:
        raise InputError(f"{where}: the map has no rows")
    width = len(rows[0])
    if width == 0:
        raise InputError(f"{where}: row 1 is empty")
    allowed = set(obstacle) | set(free)
    for r, row in enumerate(rows):
        if len(row) != width:
            raise InputError(f"{where}: row {r + 1} has {len(row)} cells, row 1 has {width} (rows must be equal)")
        bad = set(row) - allowed
        if bad:
            ch = sorted(bad)[0]
            raise InputError(f"{where}: row {r + 1} has unknown character {ch!r} "
                             f"(allowed: obstacle {obstacle!r}, free {free!r})")
    # Every character is one of the allowed ASCII ones now: the rows as one byte array, compared at once (a
    # test per cell in Python took 1.0 s on a 4096 x 4096 map, this 0.3 s, most of it the check above).
    codes = np.frombuffer("".join(rows).encode("ascii"), dtype=np.uint8).reshape(len(rows), width)
    top_first = np.isin(codes, np.frombuffer(obstacle.encode("ascii"), dtype=np.uint8))
    return np.flipud(top_first).copy()


def occupancy_to_rows(occ: np.ndarray) -> list[str]:
    """The inverse of `rows_to_occupancy`: top row first, '@' obstacle, '.' free."""
    codes = np.where(np.flipud(np.asarray(occ, dtype=bool)), ord("@"), ord(".")).astype(np.uint8)
    return [row.tobytes().decode("ascii") for row in codes]


def read_input_bytes(path: Path, what: str) -> bytes:
    """A user's input file's bytes; a missing or unreadable file is an InputError naming it."""
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: {what} not found") from None
    except OSError as e:
        raise InputError(f"{path}: cannot read {what} ({e.strerror})") from None


def _read_text(path: Path) -> str:
    data = read_input_bytes(path, "map file")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a text file (not UTF-8)") from None


def load_text_map(path: Path) -> MapData:
    """A .txt file of ASCII rows, top row first; blank lines at either end are ignored."""
    lines = [line.rstrip("\r") for line in _read_text(path).split("\n")]
    while lines and not lines[-1].strip():
        lines.pop()
    while lines and not lines[0].strip():
        lines.pop(0)
    return MapData(rows_to_occupancy(lines, str(path)), str(path))


def load_movingai_map(path: Path) -> MapData:
    """A Moving AI benchmark .map: header `type`, `height H`, `width W`, `map`, then H rows."""
    lines = [line.rstrip("\r") for line in _read_text(path).split("\n")]
    header: dict[str, str] = {}
    k = 0
    while k < len(lines) and lines[k].strip() != "map":
        parts = lines[k].split()
        if len(parts) != 2:
            raise InputError(f"{path}: line {k + 1}: expected a header line 'type|height|width VALUE' or 'map'")
        header[parts[0]] = parts[1]
        k += 1
    if k == len(lines):
        raise InputError(f"{path}: no 'map' line: not a Moving AI .map file")
    for key in ("height", "width"):
        if key not in header:
            raise InputError(f"{path}: header has no '{key}' line")
        if not header[key].isdigit() or int(header[key]) < 1:
            raise InputError(f"{path}: header '{key} {header[key]}' must be a positive whole number")
    height, width = int(header["height"]), int(header["width"])
    rows = lines[k + 1:]
    while rows and not rows[-1]:
        rows.pop()
    if len(rows) != height:
        raise InputError(f"{path}: header says height {height} but the file has {len(rows)} rows")
    for r, row in enumerate(rows):
        if len(row) != width:
            raise InputError(f"{path}: header says width {width} but row {r + 1} has {len(row)} cells")
    occ = rows_to_occupancy(rows, str(path), obstacle=MOVINGAI_OBSTACLE, free=MOVINGAI_FREE)
    return MapData(occ, str(path))


def _read_image(path: Path) -> np.ndarray:
    """Pixels as (H, W) or (H, W, C) uint8, top row first."""
    from PIL import Image, UnidentifiedImageError

    # PIL's own guard (an error past 179 M pixels) would end in a traceback; check_fits below refuses a map
    # by this machine's memory instead, with the estimate.
    Image.MAX_IMAGE_PIXELS = None
    try:
        with Image.open(path) as im:
            width, height = im.size
            check_fits(str(path), width * height)  # before the pixels are decoded
            im.load()
            if im.mode in ("I", "I;16", "I;16B", "F"):
                arr = np.asarray(im, dtype=np.float64)
                hi = 65535.0 if arr.max(initial=0) > 255 else 255.0
                return np.round(arr * 255.0 / hi).astype(np.uint8)
            if im.mode not in ("L", "LA", "RGB", "RGBA"):
                im = im.convert("RGBA" if "A" in im.mode or "transparency" in im.info else "RGB")
            return np.asarray(im)
    except FileNotFoundError:
        raise InputError(f"{path}: image file not found") from None
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as e:
        raise InputError(f"{path}: not a readable PGM/PNG image ({e})") from None


def _split_channels(pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """Gray level (mean of colour channels, as map_server does; a grey image's one channel stands for
    red, green and blue alike) and alpha as floats (or None)."""
    if pixels.ndim == 2:
        return pixels.astype(np.float64), None
    channels = pixels.shape[2]
    if channels in (2, 4):
        return pixels[..., :-1].astype(np.float64).mean(axis=2), pixels[..., -1].astype(np.float64)
    return pixels.astype(np.float64).mean(axis=2), None


def load_image_map(path: Path) -> MapData:
    """A bare PGM/PNG: dark pixels (gray < 128) are obstacles."""
    gray, _ = _split_channels(_read_image(path))
    return MapData(np.flipud(gray < 128).copy(), str(path))


def parse_flat_yaml(text: str, where: str) -> dict[str, object]:
    """The flat `key: value` YAML of map_server files (scalars, quoted strings, [a, b, c] lists)."""
    out: dict[str, object] = {}
    for n, raw in enumerate(text.splitlines(), start=1):
        line = re.sub(r"\s+#.*$", "", raw).strip()
        if not line or line.startswith("#") or line == "---":
            continue
        if ":" not in line:
            raise InputError(f"{where}: line {n}: expected 'key: value'")
        key, value = (s.strip() for s in line.split(":", 1))
        out[key] = _yaml_scalar(value)
    return out


def _yaml_scalar(value: str) -> object:
    if value.startswith("[") and value.endswith("]"):
        return [_yaml_scalar(v.strip()) for v in value[1:-1].split(",") if v.strip()]
    if len(value) >= 2 and value[0] == value[-1] and value[0] in "'\"":
        return value[1:-1]
    try:
        return ast.literal_eval(value)
    except (ValueError, SyntaxError):
        return {"true": True, "false": False}.get(value.lower(), value)


ROS_MODES = ("trinary", "scale", "raw")


def ros_occupancy_values(pixels: np.ndarray, mode: str, negate: bool, occupied_thresh: float,
                         free_thresh: float) -> np.ndarray:
    """Occupancy values (100 occupied, 0 free, -1 unknown, 0..100 scaled) exactly as nav2's map_server
    computes them (nav2_map_server map_io.cpp, loadMapFromFile), top row first.

    shade = the mean of the pixel's colour channels / 255, and in trinary mode of its alpha too (nav2
    averages alpha in, "to preserve existing behavior"); occ = shade with negate, else 1 - shade.
    - trinary: 100 if occ > occupied_thresh, 0 if occ < free_thresh, else -1;
    - scale: -1 if the pixel is not opaque, else as trinary but in between
      rint((occ - free_thresh) / (occupied_thresh - free_thresh) x 100);
    - raw: round(shade x 255) (colour channels only, negate ignored) if it is 0..100, else -1.
    """
    colour, alpha = _split_channels(pixels)
    if mode == "raw":
        values = np.floor(colour + 0.5).astype(np.int64)  # std::round: halves away from zero
        return np.where(values > 100, -1, values)
    level = colour if not (mode == "trinary" and alpha is not None) else (3.0 * colour + alpha) / 4.0
    shade = level / 255.0
    occ = shade if negate else 1.0 - shade
    values = np.full(shade.shape, -1, dtype=np.int64)
    values[occ > occupied_thresh] = 100
    values[occ < free_thresh] = 0
    if mode == "scale":
        between = (occ >= free_thresh) & (occ <= occupied_thresh)
        ratio = (occ - free_thresh) / (occupied_thresh - free_thresh)
        values[between] = np.rint(100.0 * ratio[between]).astype(np.int64)  # std::rint: halves to even
        if alpha is not None:
            values[alpha != 255] = -1
    return values


def load_ros_map(path: Path, unknown_is_free: bool = False) -> MapData:
    """A ROS map_server YAML and the image it names; unknown cells are obstacles unless `unknown_is_free`."""
    meta = parse_flat_yaml(_read_text(path), str(path))
    if "image" not in meta or not isinstance(meta["image"], str):
        raise InputError(f"{path}: key 'image' is missing (the image file's name)")
    image = path.parent / meta["image"]
    if not image.exists():
        raise InputError(f"{path}: image '{meta['image']}' named by key 'image' does not exist")

    def number(key: str, default: float | None, lo: float, hi: float) -> float:
        value = meta.get(key, default)
        if value is None:
            raise InputError(f"{path}: key '{key}' is missing")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not lo <= float(value) <= hi:
            raise InputError(f"{path}: key '{key}' is {value!r}; allowed: a number in [{lo}, {hi}]")
        return float(value)

    resolution = number("resolution", None, 1e-12, float("inf"))
    occupied_thresh = number("occupied_thresh", 0.65, 0.0, 1.0)
    free_thresh = number("free_thresh", 0.196, 0.0, 1.0)
    if free_thresh > occupied_thresh:
        raise InputError(f"{path}: free_thresh {free_thresh} is above occupied_thresh {occupied_thresh}")
    negate = meta.get("negate", 0)
    if negate not in (0, 1, True, False):
        raise InputError(f"{path}: key 'negate' is {negate!r}; allowed: 0 or 1")
    mode = meta.get("mode", "trinary")
    if mode not in ROS_MODES:
        raise InputError(f"{path}: key 'mode' is {mode!r}; allowed: {', '.join(ROS_MODES)}")
    origin = meta.get("origin", [0.0, 0.0, 0.0])
    if (not isinstance(origin, list) or len(origin) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in origin)):
        raise InputError(f"{path}: key 'origin' is {origin!r}; allowed: [x, y, yaw]")

    values = ros_occupancy_values(_read_image(image), mode, bool(negate), occupied_thresh, free_thresh)
    if mode == "raw":
        obstacle = values >= int(round(occupied_thresh * 100))
    else:
        obstacle = values > 0  # occupied, and scaled in-between values
    unknown = values < 0
    obstacle = obstacle | (unknown & (not unknown_is_free))
    return MapData(np.flipud(obstacle).copy(), str(path), resolution,
                   (float(origin[0]), float(origin[1]), float(origin[2])))


def load_map(path: str | Path, unknown_is_free: bool = False) -> MapData:
    """Read any supported map file, chosen by its ending."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".map":
        return load_movingai_map(path)
    if suffix in (".yaml", ".yml"):
        return load_ros_map(path, unknown_is_free)
    if suffix in (".pgm", ".png"):
        return load_image_map(path)
    if suffix == ".txt":
        return load_text_map(path)
    raise InputError(f"{path}: unknown map type '{suffix}' (allowed: .map, .yaml, .pgm, .png, .txt)")


@dataclass(frozen=True)
class ScenQuery:
    """One Moving AI .scen query, converted to this project's frame (CONTRACT section 1)."""

    start_cell: tuple[int, int]  # (i, j), j from the bottom
    goal_cell: tuple[int, int]
    optimal_length: float  # 8-connected, no corner cutting
    map_name: str = ""  # the map file the line names

    @property
    def start(self) -> tuple[float, float]:
        return (self.start_cell[0] + 0.5, self.start_cell[1] + 0.5)

    @property
    def goal(self) -> tuple[float, float]:
        return (self.goal_cell[0] + 0.5, self.goal_cell[1] + 0.5)


def load_scen(path: str | Path) -> list[ScenQuery]:
    """Read a Moving AI .scen file; (sx, sy) becomes cell (sx, H - 1 - sy)."""
    path = Path(path)
    lines = _read_text(path).splitlines()
    if not lines or not lines[0].startswith("version"):
        raise InputError(f"{path}: first line must be 'version 1'")
    queries = []
    for n, line in enumerate(lines[1:], start=2):
        parts = line.split()
        if not parts:
            continue
        if len(parts) != 9:
            raise InputError(f"{path}: line {n}: expected 9 fields, got {len(parts)}")
        try:
            height = int(parts[3])
            sx, sy, gx, gy = (int(v) for v in parts[4:8])
            optimal = float(parts[8])
        except ValueError:
            raise InputError(f"{path}: line {n}: a field is not a number") from None
        queries.append(ScenQuery((sx, height - 1 - sy), (gx, height - 1 - gy), optimal, parts[1]))
    return queries
