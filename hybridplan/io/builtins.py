"""The built-in scenarios and pipelines: where their files are, and their names. Nothing numerical is imported
here, so that `hybridplan list` starts at once."""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def builtin_folder(kind: str):
    """The folder of built-in `scenarios` or `pipelines`: package data when installed, the checkout's
    own folder when the package is imported from a source tree (e.g. `python -m hybridplan` there)."""
    try:
        return resources.files(f"hybridplan._{kind}")
    except ModuleNotFoundError:
        return Path(__file__).resolve().parents[2] / kind


def builtin_names() -> list[str]:
    """Names of the built-in scenarios (files `scenarios/<name>.toml`)."""
    folder = builtin_folder("scenarios")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))
