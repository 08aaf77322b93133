"""The working memory a job needs, estimated before anything large is allocated, against what the
machine has: a job that cannot fit is refused (exit 2) with the estimate, instead of being killed by the
kernel's out-of-memory killer partway through.

The estimate has three parts, each measured (benchmarks/README.md, building-size maps):
- the interpreter with numpy, scipy, numba, OMPL and matplotlib loaded: BASE_BYTES;
- the map: the occupancy, its fields (potential, signed distance, components, pinches), a lattice
  search's arrays, the report's image of it: BYTES_PER_CELL a cell (the 512 x 512 and 2048 x 2048
  benchmark jobs peaked at 353 and 1087 MiB, 187 bytes a cell between them);
- the representation: dense bases of N control points, (samples x N) for the fits and (spans x 4 x N)
  for the span polynomials, with at least four samples a control point: REPRESENTATION_BYTES x N^2;
- the population: per individual, its genes and span coefficients in parents and offspring.
"""

from __future__ import annotations

from pathlib import Path

from hybridplan.errors import InputError

BASE_BYTES = 320 * 2**20
BYTES_PER_CELL = 200
REPRESENTATION_BYTES = 160  # x (control points)^2
INDIVIDUAL_BYTES = 4096  # + 256 x control points, per individual


def available_bytes() -> int:
    """What this process may still use: the smaller of the kernel's MemAvailable and the cgroup's
    limit less its current use (a container's limit is often far below the host's memory)."""
    limits = []
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                limits.append(int(line.split()[1]) * 1024)
    except OSError:
        pass
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if limit != "max":
            used = int(Path("/sys/fs/cgroup/memory.current").read_text().strip())
            limits.append(int(limit) - used)
    except (OSError, ValueError):
        pass
    return min(limits) if limits else 2**62  # no way to tell: do not refuse


def job_bytes(cells: int, control_points: int = 0, pop_size: int = 0) -> dict[str, int]:
    """The estimate, by part (bytes); `control_points` counts start and goal too."""
    return {"base": BASE_BYTES, "map": BYTES_PER_CELL * cells,
            "representation": REPRESENTATION_BYTES * control_points**2,
            "population": pop_size * (INDIVIDUAL_BYTES + 256 * control_points)}


def _gib(n: float) -> str:
    return f"{n / 2**30:.1f} GiB"


def check_fits(what: str, cells: int, control_points: int = 0, pop_size: int = 0, copies: int = 1) -> None:
    """Refuse (InputError, naming `what`) a job whose estimated working memory, `copies` times over (an
    ablation's parallel workers), exceeds what is available."""
    parts = {name: copies * v for name, v in job_bytes(cells, control_points, pop_size).items()}
    need, have = sum(parts.values()), available_bytes()
    if need > have:
        detail = ", ".join(f"{name} {_gib(v)}" for name, v in parts.items() if v >= 2**26)
        if copies > 1:
            detail += f"; {copies} workers at once"
        raise InputError(f"{what}: needs about {_gib(need)} of working memory ({detail}), more than the "
                         f"{_gib(have)} this machine has available")
