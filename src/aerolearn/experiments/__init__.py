"""The thesis's experiments as named, seeded, reproducible runs, and the pieces they share.

The shared pieces:

* :mod:`~aerolearn.experiments.base` — the contract of an experiment (a frozen config with the
  thesis's defaults, a quick variant, a ``run`` that returns an
  :class:`~aerolearn.experiments.base.ExperimentResult`) and ``register``;
* :mod:`~aerolearn.experiments.catalog` — imports every experiment, so that they register, and
  looks them up (``names``, ``get``, ``describe``);
* :mod:`~aerolearn.experiments.run` — runs one (config, repeats, ``--beside``) and
  :mod:`~aerolearn.experiments.report` (tables in :mod:`~aerolearn.experiments.report_tables`)
  writes ``metrics.json``, the figures, ``report.md`` and the logs;
* :mod:`~aerolearn.experiments.flight` — one run label flown on one scenario (the same recipe
  wherever it flies); :mod:`~aerolearn.experiments.studies` — level studies with repeats;
* :mod:`~aerolearn.experiments.metrics` (tracking errors and the per-run summary),
  :mod:`~aerolearn.experiments.solver_stats`, :mod:`~aerolearn.experiments.estimation_stats`,
  :mod:`~aerolearn.experiments.aggregation` (repeats) and :mod:`~aerolearn.experiments.windows`
  — the metrics (m, s, per 1,000 steps); :mod:`~aerolearn.experiments.plots` — the figures;
* :mod:`~aerolearn.experiments.sensitivity` (headlines at alternative values) and
  :mod:`~aerolearn.experiments.adhoc` (the ``scenario`` experiment: any scenario file).

One package per chapter, named after the registry prefix of its experiments (so that
``aerolearn run nmhe/payload-drop`` is :mod:`aerolearn.experiments.nmhe.payload_drop`), one module
per experiment: :mod:`~aerolearn.experiments.pid` (the PID baseline),
:mod:`~aerolearn.experiments.nmhe` (ch. 3, with the Talon cascade),
:mod:`~aerolearn.experiments.slflc` (ch. 4), :mod:`~aerolearn.experiments.gp` (ch. 5),
:mod:`~aerolearn.experiments.tuning` (ch. 6) and :mod:`~aerolearn.experiments.faults` (the fault
campaign).

``aerolearn list`` prints the registered names; ``aerolearn run NAME`` runs one.
"""
