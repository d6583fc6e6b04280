"""scenarios: automated scenario tests, the application layer above :mod:`tiremodel` and :mod:`mpc`.

- :mod:`scenarios.format`: the scenario file format, TOML to a typed :class:`~tiremodel.scenario.Scenario`;
- :mod:`scenarios.dispatch`: the one dispatch of a scenario to simulation, closed loop or optimal control;
- :mod:`scenarios.expect`: the ``[expect]`` section and the figures it bounds;
- :mod:`scenarios.runner`, :mod:`scenarios.report`: ``tiremodel run`` in parallel, its HTML report and JUnit XML;
- :mod:`scenarios.grid`, :mod:`scenarios.sweep`: sweeps on a process pool or Dask, resumable;
- :mod:`scenarios.figures`: the figures; :mod:`scenarios.columns`: every CSV column explained;
- :mod:`scenarios.cli`: the ``tiremodel`` command line; :mod:`scenarios.pytest_plugin`: pytest collects scenarios;
- :mod:`scenarios.library`: the shipped scenario library (``traction/``, ``braking/``, ``characterisation/``).

Importing the package imports nothing heavy: the layers below load when a scenario runs.
"""

from .library import library_path

__all__ = ["library_path"]
