"""Report figures: the data halves, and a rendered PDF checked for its pages and text."""

from __future__ import annotations

import re

import numpy as np
import pytest
from pypdf import PdfReader

from hybridplan.cli import main
from hybridplan.front import read_front
from hybridplan.report.figures import front_data, map_data
from hybridplan.report.pipeline_report import ROWS_PER_TABLE_PAGE, convergence_data, representatives


def test_representatives_by_hand():
    values = np.array([[1.0, 10.0], [2.0, 3.0], [3.0, 2.5], [6.0, 2.0]])  # sorted by length
    reps = representatives(values, ("min", "min"))
    assert (reps.shortest, reps.safest) == (0, 3)
    assert reps.knee == 1  # farthest from the line through (0, 1) and (1, 0) after scaling
    vis = representatives(np.array([[1.0, 1.0], [2.0, 2.0], [3.0, 2.1]]), ("min", "max"))
    assert (vis.shortest, vis.safest) == (0, 2)


@pytest.fixture(scope="module")
def seeded_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("rep")
    assert main(["pipeline", "case_c", "--seed-with", "rrt", "--pop-size", "40", "--generations", "12",
                 "--seed-classes", "3", "--out", str(out), "--quiet"]) == 0
    return out


def test_figure_data_from_a_front(seeded_folder):
    front = read_front(seeded_folder / "front.json")
    data = front_data(front)
    assert np.all(np.diff(data.values[:, 0]) >= 0)
    assert set(data.classes) == set(front.run["homotopy_classes_on_front"])
    assert set(data.class_colours) == set(data.classes)
    m = map_data(front)
    assert m.field.shape == (32, 32) and np.isnan(m.field[m.occupancy]).all()
    assert m.field[15, 15] == 4  # the gap cell: obstacles (14, 15), (14, 16), (16, 14), (16, 15)
    conv = convergence_data(front)
    assert len(conv.generation) == 12 and (0 <= conv.feasible_fraction).all() and (conv.feasible_fraction <= 1).all()
    assert conv.evaluations[-1] == front.run["evaluations"]


def test_pipeline_report_pages_and_text(seeded_folder):
    front = read_front(seeded_folder / "front.json")
    reader = PdfReader(seeded_folder / "report.pdf")
    table_pages = -(-len(front.solutions) // ROWS_PER_TABLE_PAGE)
    assert len(reader.pages) == 5 + table_pages
    first = reader.pages[0].extract_text()
    assert "case_c" in first and "hindrance" in first and "rrt" in first and "homotopy classes" in first
    assert "convergence" in reader.pages[4].extract_text()
    table = reader.pages[5].extract_text()
    assert f"{front.values[np.argsort(front.values[:, 0])][0, 0]:.3f}" in table


def _fonts(reader: PdfReader) -> dict[str, bool]:
    """Each font the PDF's pages use: its name, and whether the file embeds it."""
    fonts = {}
    for page in reader.pages:
        for font in page["/Resources"].get("/Font", {}).values():
            font = font.get_object()
            descriptor = font.get("/FontDescriptor")
            for part in font.get("/DescendantFonts", []):
                descriptor = descriptor or part.get_object().get("/FontDescriptor")
            embedded = descriptor is not None and any(k in descriptor.get_object()
                                                      for k in ("/FontFile", "/FontFile2", "/FontFile3"))
            fonts[str(font["/BaseFont"])] = embedded
    return fonts


def test_the_report_uses_pdf_core_fonts_unless_its_text_needs_others(seeded_folder, tmp_path):
    """Core fonts (nothing embedded) for text they can show; a description in characters they lack makes the
    report embed TrueType, and the text comes out whole."""
    fonts = _fonts(PdfReader(seeded_folder / "report.pdf"))
    assert {"/Helvetica", "/Courier"} <= set(fonts) and not any(fonts.values())
    import json
    import shutil

    folder = tmp_path / "unicode"
    shutil.copytree(seeded_folder, folder)
    data = json.loads((folder / "front.json").read_text())
    data["scenario"]["description"] = "Gänge → Lager, Breite ≤ 2 m"  # → and ≤: not in cp1252
    (folder / "front.json").write_text(json.dumps(data))
    assert main(["report", str(folder)]) == 0
    reader = PdfReader(folder / "report.pdf")
    assert all(_fonts(reader).values())
    assert "Gänge → Lager, Breite ≤ 2 m" in reader.pages[0].extract_text()


def test_report_command_rebuilds_from_the_folder_alone(seeded_folder, tmp_path, capsys):
    (seeded_folder / "report.pdf").unlink()
    assert main(["report", str(seeded_folder)]) == 0
    assert (seeded_folder / "report.pdf").stat().st_size > 10_000
    assert main(["report", str(tmp_path)]) == 2
    assert "nothing to report" in capsys.readouterr().err


def test_a_refined_front_draws_where_its_members_came_from():
    """Few refined members get an arrow each from their original; a whole refined front gets the
    originals as points instead, exactly the distinct `refined_from` values."""
    from dataclasses import replace

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hybridplan.io.scenario_file import load_scenario
    from hybridplan.pipeline import PipelineOptions, run_pipeline
    from hybridplan.refine.options import RefineOptions
    from hybridplan.report.figures import MAX_ARROWS, draw_front

    front = run_pipeline(load_scenario("case_b"), PipelineOptions(seed_with="rrt", seed=2, pop_size=60, generations=15,
                                                                  refinement=RefineOptions(work_share=3.0)))
    originals = {s.refined_from for s in front.solutions if s.refined_from is not None}
    assert len(originals) > 0
    fig, ax = plt.subplots()
    draw_front(ax, front_data(front))
    arrows = [t for t in ax.texts if getattr(t, "arrow_patch", None) is not None]
    refined = sum(s.refined_from is not None for s in front.solutions)
    assert refined > MAX_ARROWS and not arrows
    points = next(c for c in ax.collections if c.get_label() == "refined from").get_offsets()
    assert sorted(map(tuple, np.asarray(points))) == sorted(originals)
    plt.close(fig)
    # a handful of refined members: one arrow each
    few = replace(front, solutions=tuple(s if k < 3 else replace(s, refined_from=None)
                                         for k, s in enumerate(front.solutions)))
    fig, ax = plt.subplots()
    draw_front(ax, front_data(few))
    expected = sum(s.refined_from is not None for s in few.solutions)
    assert len([t for t in ax.texts if getattr(t, "arrow_patch", None) is not None]) == expected
    plt.close(fig)


def _pages_text(pdf) -> list[str]:
    """Each page's text, but the line that says when the report was made."""
    return [re.sub(r"report made \S+", "", page.extract_text()) for page in PdfReader(pdf).pages]


def test_the_report_written_beside_the_figures_is_the_one_written_after_them(seeded_folder, tmp_path, monkeypatch):
    """With two threads the report is written by a forked child while front.png and front.html are drawn: the
    same pages as written in this process after them (HYBRIDPLAN_THREADS=1), and it was written elsewhere."""
    import os

    import hybridplan.report.pipeline_report as report
    from hybridplan.front import write_front_files

    front = read_front(seeded_folder / "front.json")
    writers = []
    real = report.write_pipeline_report

    def noted(written, folder):
        (folder / "writer.pid").write_text(str(os.getpid()))
        return real(written, folder)

    monkeypatch.setattr(report, "write_pipeline_report", noted)
    for threads in ("1", "2"):
        monkeypatch.setenv("HYBRIDPLAN_THREADS", threads)
        folder = write_front_files(front, tmp_path / threads)
        writers.append(int((folder / "writer.pid").read_text()))
        assert all((folder / name).is_file() for name in ("front.json", "front.png", "front.html", "report.pdf"))
    assert writers[0] == os.getpid() != writers[1]
    assert _pages_text(tmp_path / "1" / "report.pdf") == _pages_text(tmp_path / "2" / "report.pdf")
    assert (tmp_path / "1" / "front.png").read_bytes() == (tmp_path / "2" / "front.png").read_bytes()


def test_a_report_that_fails_in_its_child_fails_the_writing(seeded_folder, tmp_path, monkeypatch):
    """The child's failure is the parent's: an error naming report.pdf, no report or temporary file left, and
    the figures written beside it are whole."""
    import hybridplan.report.pipeline_report as report
    from hybridplan.front import write_front_files

    def broken(written, folder):
        raise ValueError("a broken report")

    monkeypatch.setattr(report, "write_pipeline_report", broken)
    monkeypatch.setenv("HYBRIDPLAN_THREADS", "2")
    with pytest.raises(RuntimeError, match="report.pdf: the process writing it ended with exit code 1"):
        write_front_files(read_front(seeded_folder / "front.json"), tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["front.csv", "front.html", "front.json", "front.png"]
