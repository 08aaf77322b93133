"""Jobs too large for the machine's memory are refused with exit 2 and the estimate, before the large
allocation happens (CONTRACT section 4)."""

from __future__ import annotations

import resource

import pytest

from hybridplan.cli import main
from hybridplan.io.budget import available_bytes, job_bytes


def _refused(argv: list[str], capsys) -> str:
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    assert main(argv) == 2
    # Refused on the estimate: the process did not grow by anything like what the job needed.
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 200 * 1024  # KiB
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0]
    return err[0]


def test_a_representation_of_100000_control_points_is_refused_with_its_estimate(tmp_path, capsys):
    scenario = tmp_path / "huge.toml"
    scenario.write_text('[map]\nwidth = 64\nheight = 64\n[task]\nstart = [0.5, 0.5]\ngoal = [60.5, 60.5]\n'
                        '[representation]\ncontrol_points = 100000\n')
    line = _refused(["pipeline", str(scenario), "--out", str(tmp_path / "out"), "--quiet"], capsys)
    need = sum(job_bytes(64 * 64, 100002).values()) / 2**30
    assert str(scenario) in line and f"needs about {need:.1f} GiB" in line and "representation" in line
    assert need > available_bytes() / 2**30
    assert not (tmp_path / "out" / "front.json").exists()


def test_a_population_too_large_is_refused_for_the_pipeline_and_the_ablation(tmp_path, capsys):
    line = _refused(["pipeline", "case_a", "--pop-size", "400000000", "--out", str(tmp_path / "p"), "--quiet"],
                    capsys)
    assert "case_a.toml" in line and "population" in line
    line = _refused(["ablation", "case_a", "--arms", "random", "--runs", "2", "--jobs", "2", "--pop-size",
                     "200000000", "--out", str(tmp_path / "a"), "--quiet"], capsys)
    assert "population" in line and "2 workers at once" in line


def test_a_map_image_too_large_is_refused_before_its_pixels_are_read(tmp_path, capsys):
    # A PGM header for 300000 x 300000 pixels (90 G cells), with no pixel data at all: only the header
    # can have been read when the job is refused.
    image = tmp_path / "floor.pgm"
    image.write_bytes(b"P5\n300000 300000\n255\n")
    scenario = tmp_path / "floor.toml"
    scenario.write_text('[map]\nfile = "floor.pgm"\n[task]\nstart = [0.5, 0.5]\ngoal = [9.5, 9.5]\n')
    line = _refused(["pipeline", str(scenario), "--out", str(tmp_path / "out"), "--quiet"], capsys)
    assert str(image) in line and "map" in line


@pytest.mark.parametrize("cells,points,pop", [(64 * 64, 10, 200), (2048 * 2048, 98, 100)])
def test_the_benchmark_jobs_fit_on_this_machine(cells, points, pop):
    # case_e and the 2048 x 2048 building-size job must never be refused here (24 GiB).
    assert sum(job_bytes(cells, points, pop).values()) < min(available_bytes(), 4 * 2**30)
