"""The paper's studies, each module importing only those above it in this list:

* :mod:`~ehss.paper.scenarios`: the simulation study's scenarios and the published Tables 2-3;
* :mod:`~ehss.paper.runs`: running and scoring the controllers (one run, many in parallel,
  metrics on a window, ours / paper);
* :mod:`~ehss.paper.unstated_choices`: the unstated choices, one at a time, and what they explain;
* :mod:`~ehss.paper.reproduction_report`: the reproduction report (Markdown and HTML);
* :mod:`~ehss.paper.reproduce`: the reproduction of Sect. 4 (``ehss reproduce``);
* :mod:`~ehss.paper.bench_study`: the experimental study on a simulated bench.
"""
