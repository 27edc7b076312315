"""Small C helpers compiled on first use (gcc), cached by a hash of source, flags and headers."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Sequence

from .errors import CosimError


def cache_dir(subdir: str) -> Path:
    """Where compiled helpers are kept ($COSIM_CACHE, else the user cache directory)."""
    if os.environ.get("COSIM_CACHE"):
        return Path(os.environ["COSIM_CACHE"]) / subdir
    base = os.environ.get("XDG_CACHE_HOME") or (Path.home() / ".cache")
    return Path(base) / "cabin-cosim" / subdir


def compile_shared(source: Path, name: str, cflags: Sequence[str], *, include_dirs: Sequence[Path] = (),
                   subdir: str = "native", extra_hash: bytes = b"") -> Path:
    """Compile ``source`` into a shared library once per (source, flags, extra) hash; atomic and cached."""
    ext = ".dll" if sys.platform == "win32" else ".dylib" if sys.platform == "darwin" else ".so"
    h = hashlib.sha256(source.read_bytes())
    h.update(" ".join(cflags).encode())
    h.update(extra_hash)
    digest = h.hexdigest()[:16]
    target = cache_dir(subdir) / digest / f"{name}{ext}"
    if target.exists():
        return target
    cc = os.environ.get("CC", "gcc")
    if shutil.which(cc) is None:
        raise CosimError(f"C compiler {cc!r} not found; install gcc or set CC")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError:   # no writable cache: build into the temp directory
        target = Path(tempfile.gettempdir()) / f"cabin-cosim-{subdir}-{digest}" / target.name
        if target.exists():
            return target
        target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".build-", suffix=ext, dir=target.parent)
    os.close(fd)
    cmd = [cc, *cflags, *[f"-I{d}" for d in include_dirs], "-o", tmp, str(source)]
    if sys.platform != "win32":
        cmd.append("-lm")
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        os.unlink(tmp)
        raise CosimError(f"compiling {source.name} failed ({' '.join(cmd)}):\n{proc.stderr.strip()}")
    os.replace(tmp, target)   # atomic: concurrent builds leave one complete file
    return target
