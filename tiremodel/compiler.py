"""CasADi functions generated to C and compiled once, cached on disk by a hash of the code.

``compile_library(name, functions)`` generates the functions' C code (one file,
self-contained: CasADi inlines the runtime parts it needs), hashes it with the
compiler, its flags and any extra sources, and builds a shared library under
the cache directory unless one with that hash is there already. A second run
of the same configuration (the same functions, hence the same code) loads the
library without compiling. The library is written to a temporary name and
renamed into place, so concurrent processes never load a half-written file.

The cache directory is ``$TIREMODEL_CACHE_DIR``, else
``$XDG_CACHE_HOME/tiremodel/compiled`` (``~/.cache/tiremodel/compiled``). The
C compiler is ``$CC``, else ``cc``.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from .errors import TireModelError
from .units import cache_home

__all__ = ["CompilerError", "CompiledLibrary", "cache_dir", "compile_library", "compile_source", "count_request",
           "generate_c"]

FLAGS: tuple[str, ...] = ("-O2", "-ffp-contract=off", "-fPIC", "-shared")
"""The compiler flags of every library (plus ``-lm``): no fused multiply-add, so that compiled code rounds as
CasADi's virtual machine does."""


class CompilerError(TireModelError, RuntimeError):
    """No C compiler, or the generated code did not compile; the message names the compiler and its first error."""


@dataclass(frozen=True)
class CompiledLibrary:
    """A shared library in the cache.

    Attributes
    ----------
    path : Path
        The ``.so`` file.
    source : Path
        The generated C beside it (kept for inspection and for export).
    digest : str
        The hash it is cached under.
    compiled : bool
        Whether this call compiled it (False: it was in the cache).
    """

    path: Path
    source: Path
    digest: str
    compiled: bool

    def function(self, name: str) -> ca.Function:
        """The compiled function ``name`` as a casadi.Function (``casadi.external``)."""
        return ca.external(name, str(self.path))


def cache_dir() -> Path:
    """Where compiled libraries are kept (module docstring)."""
    explicit = os.environ.get("TIREMODEL_CACHE_DIR")
    if explicit:
        return Path(explicit)
    return cache_home() / "compiled"


def count_request(name: str, key: str) -> int:
    """Count one more request for the code ``name`` / ``key`` on this machine; how many there have been, this one included.

    The count is kept in the cache directory (one line appended per request:
    concurrent processes do not lose one), so a caller can compile only code
    that is asked for again. 0 when the cache directory cannot be written.
    """
    where = cache_dir()
    try:
        where.mkdir(parents=True, exist_ok=True)
        path = where / f".requests-{name}-{key}"
        with open(path, "a") as f:
            f.write("+\n")
        return len(path.read_text().splitlines())
    except OSError:
        return 0


def compiler() -> str:
    """The C compiler's path; :class:`CompilerError` when there is none."""
    cc = os.environ.get("CC", "cc")
    found = shutil.which(cc)
    if found is None:
        raise CompilerError(f"no C compiler: {cc!r} is not on PATH (set CC to one, or use the Python implementation)")
    return found


def generate_c(functions: Sequence[ca.Function], name: str, directory: Path, *, header: bool = False) -> Path:
    """Write ``functions``' C code as ``directory/name.c`` (and ``name.h`` with ``header``); the C file's path."""
    gen = ca.CodeGenerator(f"{name}.c", {"with_header": header, "casadi_real": "double", "casadi_int": "long long int"})
    for f in functions:
        gen.add(f)
    directory.mkdir(parents=True, exist_ok=True)
    gen.generate(str(directory) + os.sep)
    return directory / f"{name}.c"


def compile_library(name: str, functions: Sequence[ca.Function], *, extra_sources: Sequence[str] = (),
                    extra_flags: Sequence[str] = ()) -> CompiledLibrary:
    """The shared library of ``functions`` (and C sources ``extra_sources``, given as text), from the cache or built.

    Parameters
    ----------
    name : str
        Base name of the generated file (a C identifier).
    functions : sequence of casadi.Function
        Generated into one C file; each keeps its name as the exported symbol.
    extra_sources : sequence of str
        Further C translation units, as text, compiled into the same library.
    extra_flags : sequence of str
        Compiler flags beyond :data:`FLAGS`.

    Raises
    ------
    CompilerError
        No compiler, or compilation failed.
    """
    with tempfile.TemporaryDirectory(prefix="tiremodel-gen-") as tmp:
        code = generate_c(functions, name, Path(tmp)).read_text()
    return compile_source(name, code, extra_sources=extra_sources, extra_flags=extra_flags)


def compile_source(name: str, code: str, *, extra_sources: Sequence[str] = (),
                   extra_flags: Sequence[str] = ()) -> CompiledLibrary:
    """The shared library of the C source ``code`` (and ``extra_sources``), from the cache or built.

    The parameters and errors are :func:`compile_library`'s; ``code`` is one
    C translation unit, as text.
    """
    cc = compiler()
    flags = (*FLAGS, *extra_flags)
    key = "\0".join([ca.CasadiMeta.version(), cc, *flags, code, *extra_sources])
    digest = hashlib.sha256(key.encode()).hexdigest()[:24]
    where = cache_dir() / f"{name}-{digest}"
    lib = where / f"{name}.so"
    source = where / f"{name}.c"
    if lib.is_file():
        return CompiledLibrary(lib, source, digest, compiled=False)
    try:
        where.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CompilerError(f"cache directory {where}: {exc.strerror}") from None
    sources = [source]
    source.write_text(code)
    for i, text in enumerate(extra_sources):
        extra = where / f"{name}_extra{i}.c"
        extra.write_text(text)
        sources.append(extra)
    fd, partial = tempfile.mkstemp(prefix=f".{name}-", suffix=".so", dir=where)
    os.close(fd)
    cmd = [cc, *flags, *map(str, sources), "-o", partial, "-lm"]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        os.unlink(partial)
        first = next((ln for ln in done.stderr.splitlines() if "error" in ln), done.stderr.strip()[:200])
        raise CompilerError(f"{Path(cc).name} failed on the generated {name}.c: {first}")
    os.replace(partial, lib)
    return CompiledLibrary(lib, source, digest, compiled=True)
