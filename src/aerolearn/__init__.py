"""aerolearn — optimization-based learning control of multirotor aerial robots.

Sub-packages (dependencies point one way, top to bottom):

* :mod:`aerolearn.models` — vehicle parameter sets and the single CasADi source of truth for dynamics;
* :mod:`aerolearn.references` — reference trajectories and horizon windows;
* :mod:`aerolearn.ocp` — least-squares multiple-shooting OCPs and their RTI/IPOPT backends;
* :mod:`aerolearn.control`, :mod:`aerolearn.estimation` — controllers and estimators;
* :mod:`aerolearn.sim` — the plant simulator, disturbances, the multi-rate runner and its log;
* :mod:`aerolearn.experiments` — named, seeded experiments with reports;
* :mod:`aerolearn.parallel` — repeats and sweeps on Ray.
"""

from __future__ import annotations

__version__ = "0.3.0"
