"""`quadftc reproduce`: every Section 6 study of the paper, flown through the co-simulation path,
as figures (PNG, SVG or PDF), a report.md and a metrics.json.

    studies.py         the runs to fly (pure: scenario specs, sweep grids, the tolerance criterion)
    runner.py          the transport (zenoh lock-step or in-process) and the parallel pool
    envelope.py        the fault-tolerance sweep of Section 6.2.1 (grid, then bisection at the edges)
    stability_plots.py (C1), (C2) of Theorem 1 for the Section 6 parameters, Fig. 3/4 analogues
    figures.py         Fig. 5-11 analogues and the envelope figure (matplotlib, Agg)
    report.py          report.md, metrics.json and the README section
    pipeline.py        reproduce(): every study, then the figures and the report
"""

FIGURE_FORMATS = ("png", "svg", "pdf")  # `quadftc reproduce --format`; the first is the default
