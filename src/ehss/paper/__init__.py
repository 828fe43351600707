"""The reproduction of the paper: its simulation study (Sect. 4.1, Tables 2-3, Figs 3-7), the
study of the choices it does not state, and its experimental study on a simulated bench
(Sect. 4.2, Tables 4-5, Figs 9-13). The user's own campaigns are :mod:`ehss.study`.

Each module imports only those above it in this list:

* :mod:`~ehss.paper.published`: the published values (Tables 2-5) and what the text states;
* :mod:`~ehss.paper.scenarios`: the simulation study's scenarios
  (:func:`~ehss.paper.scenarios.paper_setup`);
* :mod:`~ehss.paper.runs`: running and scoring the controllers (one run, many in parallel,
  metrics on a window, ours / paper);
* :mod:`~ehss.paper.settings`: the conditions of a reproduction
  (:class:`~ehss.paper.settings.ReproduceSettings`);
* :mod:`~ehss.paper.unstated_choices`: the unstated choices, one at a time, and what they
  explain (``ehss reproduce --sensitivity``);
* :mod:`~ehss.paper.reproduction`: what a reproduction produced, as ``results.json``;
* :mod:`~ehss.paper.reproduction_outputs`: its tables, figures and console text;
* :mod:`~ehss.paper.reproduction_report`: its report (Markdown and HTML);
* :mod:`~ehss.paper.warmup`: the second process that compiles a cold cache alongside;
* :mod:`~ehss.paper.reproduce`: the reproduction itself (``ehss reproduce``);
* :mod:`~ehss.paper.bench_setup`: the simulated bench and its uncertainties;
* :mod:`~ehss.paper.bench_report`: the bench study's tables, prose and report;
* :mod:`~ehss.paper.bench_study`: the bench study (``ehss experiment``).

Nothing below this package imports it (the command line, above it, does).
"""
