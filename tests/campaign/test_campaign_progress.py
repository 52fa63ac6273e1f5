"""The progress bar the campaigns and the reproduction draw on stderr (tqdm, as installed)."""

from __future__ import annotations

from quadftc.campaign.progress import Bar


def test_the_bar_shows_nothing_until_it_knows_a_total_then_counts_to_it(capsys):
    bar = Bar(True, "loe-sweep")
    assert capsys.readouterr().err == ""  # a bar of no total drew "0run [00:00, ?run/s]"
    bar.grow(12, "loe-sweep")
    assert "0/12" in capsys.readouterr().err
    bar.tick(12)
    bar.close()
    drawn = capsys.readouterr().err
    assert "12/12" in drawn and "0run" not in drawn


def test_a_disabled_bar_draws_nothing(capsys):
    bar = Bar(False)
    bar.grow(3, "x")
    bar.tick(3)
    bar.close()
    assert capsys.readouterr().err == ""
