"""The one C compiler wrapper: everything cabin-cosim compiles (FMUs, the table FMU, the kernel) goes
through :func:`compile_library`, cached under one cache root.

A failed compile raises :class:`CompileError` whose first line names the first diagnostic as gcc
printed it (``file:line:col``, the author's own file: sources are compiled where they live, only
generated files sit in the build folder) and that keeps the build folder, with the command and the
full compiler output in ``build.log``, for inspection.
"""

from __future__ import annotations

import hashlib
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Sequence

from .errors import CosimError

#: Library suffix of this platform.
LIB_EXT = ".dll" if sys.platform == "win32" else ".dylib" if sys.platform == "darwin" else ".so"
_DIAGNOSTIC = re.compile(r"^(?P<where>[^\s:][^:]*:\d+(?::\d+)?): (?:fatal )?(?:error|warning): ", re.M)


class CompileError(CosimError):
    """The C compiler refused a source; ``build_dir`` is the folder kept for inspection."""

    def __init__(self, message: str, build_dir: Path | None = None) -> None:
        super().__init__(message)
        self.build_dir = build_dir


def cache_dir(subdir: str) -> Path:
    """Where compiled things are kept: ``$COSIM_CACHE/<subdir>``, else the user cache directory."""
    if os.environ.get("COSIM_CACHE"):
        return Path(os.environ["COSIM_CACHE"]) / subdir
    base = os.environ.get("XDG_CACHE_HOME") or (Path.home() / ".cache")
    return Path(base) / "cabin-cosim" / subdir


def writable_dir(path: Path, fallback_name: str) -> Path:
    """``path`` created, or a folder in the temp directory when it cannot be (read-only home)."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        if os.access(path, os.W_OK):
            return path
    except OSError:
        pass
    alt = Path(tempfile.gettempdir()) / f"cabin-cosim-{fallback_name}"
    alt.mkdir(parents=True, exist_ok=True)
    return alt


def compiler() -> str:
    """The C compiler ($CC, else gcc); a missing compiler is a one-line error."""
    cc = os.environ.get("CC", "gcc")
    if shutil.which(cc) is None:
        raise CosimError(f"C compiler {cc!r} not found; install gcc or set CC")
    return cc


def _headline(stderr: str) -> str:
    m = _DIAGNOSTIC.search(stderr)
    if m is None:
        return stderr.strip().splitlines()[0] if stderr.strip() else "no compiler output"
    line = stderr[m.start():].splitlines()[0]
    return line


def compile_library(sources: Sequence[Path], out: Path, cflags: Sequence[str], *,
                    include_dirs: Sequence[Path] = (), libs: Sequence[str] = ("-lm",),
                    what: str | None = None, build_dir: Path | None = None) -> Path:
    """Compile ``sources`` into the shared library ``out`` (written atomically).

    ``build_dir`` is the folder that holds generated files of this build: on failure it is kept
    (the command and the compiler output go into ``build.log`` there) and named in the error.
    """
    cc = compiler()
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".build-", suffix=LIB_EXT, dir=out.parent)
    os.close(fd)
    cmd = [cc, *cflags, *[f"-I{d}" for d in include_dirs], "-o", tmp, *[str(s) for s in sources]]
    if sys.platform != "win32":
        cmd += list(libs)
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        os.unlink(tmp)
        label = what or out.name
        keep = ""
        if build_dir is not None:
            (build_dir / "build.log").write_text(f"$ {shlex.join(cmd)}\n\n{proc.stderr}")
            keep = f"; build folder kept: {build_dir} (command and full output in build.log)"
        raise CompileError(f"compiling {label} failed (warnings are errors): {_headline(proc.stderr)}{keep}\n"
                           f"{proc.stderr.strip()}", build_dir)
    os.replace(tmp, out)   # atomic: concurrent builds leave one complete file
    return out


def compile_shared(source: Path, name: str, cflags: Sequence[str], *, include_dirs: Sequence[Path] = (),
                   subdir: str = "native", extra_hash: bytes = b"") -> Path:
    """One C file compiled into a cached shared library, once per (source, flags, extra) hash."""
    h = hashlib.sha256(source.read_bytes())
    h.update(" ".join(cflags).encode())
    h.update(extra_hash)
    digest = h.hexdigest()[:16]
    folder = writable_dir(cache_dir(subdir), f"{subdir.replace('/', '-')}")
    target = folder / digest / f"{name}{LIB_EXT}"
    if target.exists():
        return target
    return compile_library([source], target, cflags, include_dirs=include_dirs, what=source.name)
