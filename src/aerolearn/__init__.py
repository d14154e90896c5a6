"""aerolearn — optimization-based learning control of multirotor aerial robots.

The package is drawn in layers, lowest first; a module imports only the layers below its own
(``make lint`` checks it; ``docs/architecture.md`` draws it):

* the foundation: :mod:`aerolearn.config`, :mod:`aerolearn.errors`, :mod:`aerolearn.atomic`,
  :mod:`aerolearn.interfaces` (the protocol types) and :mod:`aerolearn.log` (the run log);
* :mod:`aerolearn.models` (vehicles, the CasADi equations of motion) and
  :mod:`aerolearn.references` (trajectories);
* :mod:`aerolearn.ocp` (least-squares OCPs and their backends) and :mod:`aerolearn.io` (flight
  logs);
* :mod:`aerolearn.estimation`, :mod:`aerolearn.learning` and, beside them, :mod:`aerolearn.sim`
  (the plant simulator, driven through the protocol types);
* :mod:`aerolearn.control`; then :mod:`aerolearn.scenarios` and :mod:`aerolearn.parallel`;
  :mod:`aerolearn.recipes`; :mod:`aerolearn.tuning`;
* :mod:`aerolearn.experiments` (named, seeded experiments with reports); then the applications
  (:mod:`aerolearn.envs`, :mod:`aerolearn.replay`, :mod:`aerolearn.compare`) and the command line.
"""

from __future__ import annotations

__version__ = "0.3.0"
