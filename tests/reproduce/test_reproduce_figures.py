"""The figures as a page needs them, drawn from made-up data (tests/reproduce/synthetic.py): text
no smaller than the print-size floor, titles and labels inside the figure and their panels, a unit
on every axis that shows numbers; and the three file formats of `quadftc reproduce --format`."""

from __future__ import annotations

import re

import pytest
from tests.reproduce.synthetic import figure_makers

from quadftc.reproduce import FIGURE_FORMATS
from quadftc.reproduce import figures as F
from quadftc.reproduce.pipeline import FIGURES, figure_files

UNIT = re.compile(r"\[[^\]]+\]")  # "[m]", "[deg/s]", "[–]" for a dimensionless quantity


@pytest.fixture(scope="module")
def drawn():
    """Every figure of the report, made ready for print and drawn (so every text is laid out)."""
    figs = {key: F.print_ready(make()) for key, make in figure_makers().items()}
    yield figs
    for fig in figs.values():
        F.close(fig)


def _texts(fig):
    return [t for t in fig.findobj(F.Text) if t.get_visible() and t.get_text().strip()]


def _tick_labels(ax) -> list:
    return [
        t
        for axis in ("x", "y", "z")
        if hasattr(ax, f"get_{axis}ticklabels")
        for t in getattr(ax, f"get_{axis}ticklabels")()
    ]


@pytest.mark.slow
def test_every_figure_of_the_report_is_checked(drawn):
    assert set(drawn) == set(FIGURES)


@pytest.mark.slow
def test_no_text_smaller_than_the_print_floor(drawn):
    for key, fig in drawn.items():
        floor = F.min_font_pt(fig)
        small = {(t.get_text()[:30], t.get_fontsize()) for t in _texts(fig) if t.get_fontsize() < floor - 1e-9}
        assert not small, (key, floor, sorted(small)[:5])
        for ax in fig.axes:
            for label in _tick_labels(ax):
                assert label.get_fontsize() >= floor - 1e-9, (key, label.get_text())


@pytest.mark.slow
def test_titles_and_labels_fit(drawn):
    for key, fig in drawn.items():
        renderer = fig.canvas.get_renderer()
        width, height = fig.bbox.width, fig.bbox.height
        # tick labels are left out: matplotlib keeps labels of ticks beyond the axis limits,
        # which it never draws
        ticks = {id(t) for ax in fig.axes for t in _tick_labels(ax)}
        for t in (t for t in _texts(fig) if id(t) not in ticks):
            box = t.get_window_extent(renderer)
            # one pixel of slack: the extent is rounded outwards
            assert box.x0 >= -1 and box.x1 <= width + 1 and box.y0 >= -1 and box.y1 <= height + 1, (key, t.get_text())
        for title, room in F._titles(fig):
            assert title.get_window_extent(renderer).width <= room + 1, (key, title.get_text())


@pytest.mark.slow
def test_every_axis_that_shows_numbers_has_a_unit(drawn):
    for key, fig in drawn.items():
        for ax in (ax for ax in fig.axes if ax.axison):  # a panel switched off shows no axes
            for axis in ("x", "y", "z"):
                ticks = getattr(ax, f"get_{axis}ticklabels", None)
                if ticks is None or not any(t.get_visible() and t.get_text() for t in ticks()):
                    continue
                label = getattr(ax, f"get_{axis}label")()
                assert UNIT.search(label), (key, ax.get_title(), axis, label)


def test_each_format_is_written_as_its_kind_and_repeatably(tmp_path):
    fig = F.print_ready(figure_makers()["c2"]())
    try:
        magic = {"png": b"\x89PNG\r\n\x1a\n", "svg": b"<?xml", "pdf": b"%PDF-"}
        for fmt in FIGURE_FORMATS:
            a = F.save(fig, tmp_path / "a" / f"c2.{fmt}", 80).read_bytes()
            b = F.save(fig, tmp_path / "b" / f"c2.{fmt}", 80).read_bytes()
            assert a.startswith(magic[fmt]) and len(a) > 5000, fmt
            assert a == b, f"{fmt}: the same figure must give the same bytes (no dates inside)"
        pdf = (tmp_path / "a" / "c2.pdf").read_bytes()
        assert b"/FontFile2" in pdf and b"/Type3" not in pdf  # TrueType fonts embedded, no Type 3
        svg = (tmp_path / "a" / "c2.svg").read_text()
        assert "<dc:date>" not in svg
    finally:
        F.close(fig)


def test_file_names_follow_the_format():
    assert figure_files() == FIGURES
    svg = figure_files("svg")
    assert svg["fig7"] == "fig7_estimates.svg" and set(svg) == set(FIGURES)
    assert all(name.endswith(".pdf") for name in figure_files("pdf").values())


def test_cli_format_option():
    from quadftc.cli import build_parser

    parser = build_parser()
    assert parser.parse_args(["reproduce"]).format == "png"
    assert parser.parse_args(["reproduce", "--format", "pdf"]).format == "pdf"
    with pytest.raises(SystemExit):
        parser.parse_args(["reproduce", "--format", "jpeg"])
