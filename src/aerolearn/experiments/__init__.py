"""The thesis's experiments as named, seeded, reproducible runs, and the pieces they share.

* :mod:`~aerolearn.experiments.base` — the registry and the contract of an experiment (a frozen
  config with the thesis's defaults, a quick variant, a ``run`` that returns an
  :class:`~aerolearn.experiments.base.ExperimentResult`);
* :mod:`~aerolearn.experiments.report` — runs one and writes ``metrics.json``, the figures,
  ``report.md`` and the logs;
* :mod:`~aerolearn.experiments.flight` — one run label flown on one scenario (the same recipe
  wherever it flies); :mod:`~aerolearn.experiments.studies` — level studies with repeats;
* :mod:`~aerolearn.experiments.metrics` and :mod:`~aerolearn.experiments.plots` — the metrics
  (m, s, per 1,000 steps) and figures every report uses;
* one module per chapter: ``pid``, ``nmhe`` and ``cascade`` (ch. 3), ``slflc`` and
  ``slflc_aerial`` (ch. 4), ``gp`` (ch. 5), ``tuning`` (ch. 6), plus ``faults`` (the fault
  campaign), ``sensitivity`` (headlines at alternative values) and ``adhoc`` (any scenario file);
* :mod:`~aerolearn.experiments.catalog` imports them all, so that they register.

``aerolearn list`` prints the registered names; ``aerolearn run NAME`` runs one.
"""
