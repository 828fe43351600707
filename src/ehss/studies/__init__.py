"""The paper's studies, each module importing only those above it in this list:

* :mod:`~ehss.studies.paper`: the simulation study's scenarios and the published Tables 2-3;
* :mod:`~ehss.studies.runs`: running and scoring the controllers (one run, many in parallel,
  metrics on a window, ours / paper);
* :mod:`~ehss.studies.sensitivity`: the unstated choices, one at a time, and what they explain;
* :mod:`~ehss.studies.report`: the reproduction report (Markdown and HTML);
* :mod:`~ehss.studies.reproduce`: the reproduction of Sect. 4 (``ehss reproduce``);
* :mod:`~ehss.studies.experiment`: the experimental study on a simulated bench.
"""
