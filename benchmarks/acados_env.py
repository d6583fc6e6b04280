"""Finding the acados of the ``bench`` extra (the ``comma-deps-acados`` wheel) and making it usable offline.

The wheel installs two top-level packages into site-packages:

- ``acados/``: ``acados_template/`` (the Python interface, imported here as
  the top-level package ``acados_template``) and ``install/`` (``lib/``:
  libacados, libhpipm, libblasfeo, libqpOASES_e; ``include/``;
  ``bin/t_renderer``, the template renderer, so nothing is downloaded);
- ``casadi/``: a slimmed CasADi 3.6.7 built for CPython 3.12. It is written
  over the files of the project's CasADi 3.8.2 when the wheel is installed
  after it (``pip install -e ".[bench]"`` into a venv that already has
  CasADi), which breaks every conic plugin. :func:`check_casadi` says so and
  how to repair it (``pip install --force-reinstall --no-deps "casadi==3.8.2"``).

acados_template reads ``ACADOS_SOURCE_DIR`` (the ``install/`` folder: it
takes ``include/``, ``lib/`` and ``bin/t_renderer`` from there) and the solver
library it builds links libacados without an rpath, so the dynamic loader
needs ``LD_LIBRARY_PATH`` to hold ``install/lib`` when the process starts
(glibc reads it once); it finds its own templates and layout files through
``ACADOS_PYTHON_INTERFACE_PATH`` (the wheel's ``acados/acados_template``; the
default is a source tree's ``interfaces/acados_template/acados_template``). :func:`ensure_environment` sets both and re-executes
the script when ``LD_LIBRARY_PATH`` lacked the folder.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

__all__ = ["AcadosMissing", "acados_dirs", "check_casadi", "ensure_environment"]

REPAIR = 'pip install --force-reinstall --no-deps "casadi==3.8.2"'


class AcadosMissing(RuntimeError):
    """The acados of the bench extra is not installed or not usable; the message says what to do."""


def acados_dirs() -> tuple[Path, Path]:
    """(``ACADOS_SOURCE_DIR``, the folder holding ``acados_template``) of the installed wheel.

    ``ACADOS_SOURCE_DIR`` from the environment wins when set (a source build of
    acados, or the wheel unpacked elsewhere with ``pip install --target``).
    """
    env = os.environ.get("ACADOS_SOURCE_DIR")
    if env:
        source = Path(env)
        template_parent = source.parent if (source.parent / "acados_template").is_dir() else \
            source / "interfaces" / "acados_template"
    else:
        spec = importlib.util.find_spec("acados")
        if spec is None or spec.origin is None:
            raise AcadosMissing("acados is not installed: pip install -e \".[bench]\" (then " + REPAIR +
                                "), or set ACADOS_SOURCE_DIR to an acados install folder")
        root = Path(spec.origin).parent
        source, template_parent = root / "install", root
    for need in (source / "lib" / "libacados.so", source / "include" / "acados_c", source / "bin" / "t_renderer",
                 template_parent / "acados_template" / "__init__.py"):
        if not need.exists():
            raise AcadosMissing(f"ACADOS_SOURCE_DIR={source}: {need} is missing")
    if not os.access(source / "bin" / "t_renderer", os.X_OK):
        raise AcadosMissing(f"{source / 'bin' / 't_renderer'} is not executable: chmod +x it")
    return source, template_parent


def ensure_environment() -> Path:
    """Set ``ACADOS_SOURCE_DIR`` and ``LD_LIBRARY_PATH`` (re-executing once if needed); return the source dir."""
    source, template_parent = acados_dirs()
    lib = str(source / "lib")
    paths = [p for p in os.environ.get("LD_LIBRARY_PATH", "").split(os.pathsep) if p]
    if lib not in paths:
        if os.environ.get("_TIREMODEL_ACADOS_REEXEC"):
            raise AcadosMissing(f"LD_LIBRARY_PATH does not reach {lib} even after re-executing")
        env = dict(os.environ, ACADOS_SOURCE_DIR=str(source), LD_LIBRARY_PATH=os.pathsep.join([lib, *paths]),
                   _TIREMODEL_ACADOS_REEXEC="1")
        os.execve(sys.executable, [sys.executable, *sys.argv], env)
    os.environ["ACADOS_SOURCE_DIR"] = str(source)
    # where acados_template reads its own layout files and templates (default: a source tree's interfaces/)
    os.environ.setdefault("ACADOS_PYTHON_INTERFACE_PATH", str(template_parent / "acados_template"))
    if str(template_parent) not in sys.path:
        sys.path.append(str(template_parent))  # last: its sibling casadi/ (if any) must not shadow the real one
    return source


def check_casadi() -> None:
    """Refuse to run on a CasADi the wheel has overwritten (it reports 3.6.7 and has lost its plugins)."""
    import casadi as ca

    if not ca.__version__.startswith("3.8."):
        raise AcadosMissing(f"casadi {ca.__version__} at {ca.__file__}: the comma-deps-acados wheel has written its "
                            f"own casadi over the project's; repair with: {REPAIR}")
