"""The map frame: metres of a map with a resolution, against the planner's cells (CONTRACT section 1).

map point = origin + R(yaw) (resolution x cell point), with (origin x, origin y, yaw) the world pose of the
map's lower-left corner (ROS map_server's `origin`), R(yaw) the rotation by the origin's yaw.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MapFrame:
    resolution: float  # metres per cell
    origin: tuple[float, float, float]  # x, y (metres), yaw (radians)

    def _rotation(self) -> np.ndarray:
        c, s = np.cos(self.origin[2]), np.sin(self.origin[2])
        return np.array([[c, -s], [s, c]])

    def to_map(self, cells: np.ndarray) -> np.ndarray:
        """(..., 2) cell points -> map-frame metres."""
        cells = np.asarray(cells, dtype=np.float64)
        return np.asarray(self.origin[:2]) + self.resolution * cells @ self._rotation().T

    def to_cells(self, metres: np.ndarray) -> np.ndarray:
        """(..., 2) map-frame metres -> cell points (the inverse of `to_map`)."""
        metres = np.asarray(metres, dtype=np.float64)
        return (metres - np.asarray(self.origin[:2])) @ self._rotation() / self.resolution

    def yaw_to_map(self, yaw: np.ndarray) -> np.ndarray:
        """Headings in the cell frame -> headings in the map frame."""
        return np.asarray(yaw, dtype=np.float64) + self.origin[2]

    def as_dict(self) -> dict:
        return {"resolution": self.resolution, "origin": list(self.origin)}

    @classmethod
    def from_dict(cls, data: dict) -> MapFrame:
        return cls(float(data["resolution"]), tuple(float(v) for v in data["origin"]))
