"""Plots as matplotlib users expect: titles name the run as the user named it; every plot
function draws into the caller's Axes (``ax=``) or Figure/SubFigure (``fig=``) and returns
the figure; paper_setup says which derivative mode it uses (ehss reproduce's differs)."""

from __future__ import annotations

import logging

import pytest
from matplotlib.figure import Figure

import ehss
from ehss.paper.scenarios import paper_setup
from ehss.reports.plots import (
    plot_comparison,
    plot_error,
    plot_estimates,
    plot_overview,
    plot_tracking,
    plot_tracking_and_error,
)
from ehss.simulation import SimSettings


@pytest.fixture(scope="module")
def result():
    sc = paper_setup("ESMO-OCNCS", sim=SimSettings(duration="5 ms", dt="10 us"))
    assert sc.name == "ESMO-OCNCS" and sc.controller.type_name == "OCNCS"
    return ehss.simulate(sc)


def test_titles_name_the_run_as_the_user_named_it(result):
    fig = plot_overview(result)
    assert fig.get_suptitle() == "Run overview: ESMO-OCNCS"
    fig = plot_tracking_and_error(result)
    assert fig.get_suptitle() == "Tracking performance: ESMO-OCNCS"


def test_every_plot_draws_into_the_callers_axes_or_figure(result):
    root = Figure(layout="constrained")
    left, right = root.subfigures(1, 2)
    assert plot_overview(result, fig=left) is left and left.axes and not right.axes
    assert plot_tracking_and_error(result, fig=right) is right and len(right.axes) == 2
    assert plot_estimates(result, fig=root.subfigures(1, 1)) is not None
    fig = Figure()
    a, b, c = fig.subplots(1, 3)
    assert plot_tracking(result, ax=a) is fig and a.lines
    assert plot_error(result, ax=b) is fig and b.lines
    assert plot_comparison({"run": result}, ax=c) is fig and c.lines
    with pytest.raises(ehss.errors.ConfigError, match="fig must be a matplotlib Figure"):
        plot_overview(result, fig=a)


def test_paper_setup_says_which_derivatives_it_uses(caplog):
    with caplog.at_level(logging.INFO, logger="ehss"):
        paper_setup("OCNCS")
        paper_setup("OCNCS", derivative="simulink")
    msgs = [r.getMessage() for r in caplog.records if r.name == "ehss"]
    assert msgs[0] == ("paper_setup('OCNCS'): derivative='analytic' (ehss reproduce uses "
                       "'simulink': pass derivative='simulink' for its numbers)")
    assert msgs[1].endswith("derivative='simulink' (as ehss reproduce)")
