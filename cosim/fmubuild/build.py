"""Build FMI 2.0 / 3.0 FMUs from a model directory, cached by a hash of all inputs.

``ensure_fmu(model_dir, "2.0")`` returns the path of an up-to-date ``.fmu``; it compiles only when
a source (table, C files, glue, generator, unit table, FMI headers, flags) changed. Binaries are
compiled once per source hash (:func:`compile_binary`) and packed into archives (:func:`package`);
a model whose token lives in its resources (``TOKEN = "resources"``, e.g. the CSV-table FMU) reuses
one binary for many archives. Everything is written to a temporary name and renamed into place,
so concurrent builds are safe. A compile error names the model's own file and line and keeps the
build folder (``build-<id>-...`` next to the cache entry).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import time
import uuid
import zipfile
from pathlib import Path
from typing import Mapping

from ..errors import CosimError
from ..native import LIB_EXT, CompileError, cache_dir, compile_library, writable_dir
from . import generate
from .spec import ModelSpec, load_model

PACKAGE_DIR = Path(__file__).resolve().parent
GLUE_DIR = PACKAGE_DIR / "glue"
GLUE_FILES = ("fmi_glue.c", "model_api.h")
# -fvisibility=hidden: only the fmi* entry points (marked by the FMI headers) are exported, so two
# of our FMUs loaded into one process (even RTLD_GLOBAL) never bind each other's model_* functions;
# -ffp-contract=off: no fused multiply-add, the arithmetic of the source (and of numpy) bit for bit
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-ffp-contract=off", "-Wall", "-Wextra",
          "-Werror")
LDLIBS = ("-lm",)
FMI_HEADERS = {
    2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
    3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"),
}
#: files whose content changes what is generated
GENERATOR_FILES = (PACKAGE_DIR / "variables.py", PACKAGE_DIR / "spec.py", PACKAGE_DIR / "generate.py",
                   PACKAGE_DIR / "build.py", PACKAGE_DIR.parent / "units.py")
STALE_AFTER_S = 3600.0


def build_root() -> Path:
    """Where built FMUs are cached: COSIM_FMU_BUILD_DIR if set, else the cabin-cosim cache (``fmus``)."""
    env = os.environ.get("COSIM_FMU_BUILD_DIR")
    return writable_dir(Path(env) if env else cache_dir("fmus"), "fmus")


def fmi_major(fmi_version: str | int) -> int:
    """Map "2", "2.0", 2, "3", "3.0", 3 to 2 or 3."""
    s = str(fmi_version).strip()
    if s in ("2", "2.0"):
        return 2
    if s in ("3", "3.0"):
        return 3
    raise CosimError(f"unsupported FMI version {fmi_version!r}; use '2.0' or '3.0'")


def platform_dir(major: int) -> str:
    """The binaries/ folder of this platform (FMI 2 ``linux64``, FMI 3 ``x86_64-linux``)."""
    import fmpy
    return fmpy.platform if major == 2 else fmpy.platform_tuple


def fmi_header_dir() -> Path:
    import fmpy

    d = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (d / "fmi3Functions.h").is_file():
        raise CosimError(f"FMI headers not found in {d}; install fmpy>=0.3.20")
    return d


def source_hash(spec: ModelSpec) -> str:
    """Hash of everything a binary depends on except the FMI version (FMI2 guid == FMI3 token)."""
    h = hashlib.sha256()
    items = [("table", spec.directory / "variables.py")]
    items += [(f"model/{p.name}", p) for p in spec.sources]
    items += [(f"glue/{n}", GLUE_DIR / n) for n in GLUE_FILES]
    items += [(f"gen/{p.name}", p) for p in GENERATOR_FILES]
    hdr = fmi_header_dir()
    items += [(f"fmi/{n}", hdr / n) for v in (2, 3) for n in FMI_HEADERS[v]]
    for label, path in items:
        h.update(label.encode() + b"\0" + path.read_bytes() + b"\0")
    h.update(" ".join(CFLAGS + LDLIBS).encode())
    return h.hexdigest()


def token_from_hash(digest: str) -> str:
    d = digest[:32]
    return "{" + f"{d[:8]}-{d[8:12]}-{d[12:16]}-{d[16:20]}-{d[20:32]}" + "}"


def write_sources(spec: ModelSpec, major: int, token: str, dest: Path, *, copy_model: bool = True) -> list[str]:
    """Write the rebuildable source tree into ``dest`` (the model's own files only with ``copy_model``);
    return the C file names of the archive's source list."""
    dest.mkdir(parents=True, exist_ok=True)
    for n in GLUE_FILES:
        shutil.copy2(GLUE_DIR / n, dest / n)
    hdr = fmi_header_dir()
    for n in FMI_HEADERS[major]:
        shutil.copy2(hdr / n, dest / n)
    if copy_model:
        for p in spec.sources:
            shutil.copy2(p, dest / p.name)
    (dest / "model_vars.h").write_text(generate.c_header(spec, token))
    (dest / "model_vars.c").write_text(generate.c_table(spec))
    (dest / "fmi_config.h").write_text(generate.c_config(major))
    return ["fmi_glue.c", "model_vars.c", *[p.name for p in spec.c_sources]]


def _cache_folder(spec: ModelSpec) -> Path:
    # one cache folder per model directory, so stale-build cleanup never touches another model
    return build_root() / f"{spec.identifier}-{hashlib.sha256(str(spec.directory).encode()).hexdigest()[:8]}"


def compile_binary(spec: ModelSpec, major: int, *, digest: str | None = None, force: bool = False) -> Path:
    """The model's shared library for FMI ``major``, compiled once per source hash.

    The model's C files are compiled where they live (so gcc cites them), the glue and the
    generated files from a build folder; on failure that folder is kept and named in the error.
    """
    digest = digest or source_hash(spec)
    folder = _cache_folder(spec)
    so = folder / f"{spec.identifier}-fmi{major}-{digest[:16]}{LIB_EXT}"
    if so.is_file() and not force:
        return so
    folder.mkdir(parents=True, exist_ok=True)
    work = folder / f"build-{spec.identifier}-fmi{major}-{digest[:16]}-{uuid.uuid4().hex[:8]}"
    src = work / "sources"
    write_sources(spec, major, token_from_hash(digest), src, copy_model=False)
    label = f"{spec.identifier} (FMI {major}.0, model directory {spec.directory})"
    compile_library([src / "fmi_glue.c", src / "model_vars.c", *spec.c_sources], so, CFLAGS,
                    include_dirs=[src], libs=LDLIBS, what=label, build_dir=work)
    shutil.rmtree(work, ignore_errors=True)
    _remove_stale(so, f"{spec.identifier}-fmi{major}-", LIB_EXT)
    for failed in folder.glob(f"build-{spec.identifier}-fmi{major}-*"):   # earlier failed builds
        if (failed / "build.log").is_file():
            shutil.rmtree(failed, ignore_errors=True)
    return so


def _zip_tree(root: Path, out: Path) -> None:
    tmp = out.with_name(f".{out.name}.{uuid.uuid4().hex[:8]}.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        for path in sorted(root.rglob("*")):
            if path.is_file():
                info = zipfile.ZipInfo(path.relative_to(root).as_posix(), date_time=(2020, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                zf.writestr(info, path.read_bytes())
    os.replace(tmp, out)  # atomic on POSIX: readers see the old file or the complete new one


def package(spec: ModelSpec, major: int, binary: Path, out: Path, *, token: str | None = None,
            digest: str | None = None, resources: Mapping[str, bytes | str] | None = None) -> Path:
    """Write the FMU archive ``out``: model description (with ``token``, default the build's), the
    binary, the sources it was compiled from and ``resources`` (file name -> content)."""
    digest = digest or source_hash(spec)
    build_token = token_from_hash(digest)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f".{spec.identifier}-fmi{major}-", dir=out.parent) as tmp:
        root = Path(tmp) / "fmu"
        c_files = write_sources(spec, major, build_token, root / "sources")
        if major == 2:
            md = generate.model_description_fmi2(spec, token or build_token, c_files)
        else:
            md = generate.model_description_fmi3(spec, token or build_token)
            (root / "sources" / "buildDescription.xml").write_text(generate.build_description_fmi3(spec, c_files))
        (root / "modelDescription.xml").write_text(md)
        bindir = root / "binaries" / platform_dir(major)
        bindir.mkdir(parents=True)
        shutil.copyfile(binary, bindir / f"{spec.identifier}{LIB_EXT}")
        for name, content in (resources or {}).items():
            path = root / "resources" / name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(content.encode() if isinstance(content, str) else content)
        _zip_tree(root, out)
    return out


def fmu_path(model_dir: Path, fmi_version: str) -> Path:
    """Where ``ensure_fmu`` puts (or would put) the FMU for the current sources."""
    spec = load_model(Path(model_dir))
    return _out_path(spec, fmi_major(fmi_version), source_hash(spec))


def _out_path(spec: ModelSpec, major: int, digest: str) -> Path:
    return _cache_folder(spec) / f"{spec.identifier}-fmi{major}-{digest[:16]}.fmu"


def ensure_fmu(model_dir: Path, fmi_version: str = "2.0", *, force: bool = False) -> Path:
    """Return the path of an up-to-date FMU for ``model_dir``, building it if needed.

    The file name carries a hash of all inputs, so a changed source gives a new file and an
    unchanged one is reused. ``force=True`` rebuilds anyway. A compile error raises
    :class:`cosim.native.CompileError` naming the model's file:line and the kept build folder.
    """
    spec = load_model(Path(model_dir))
    major = fmi_major(fmi_version)
    digest = source_hash(spec)
    out = _out_path(spec, major, digest)
    if force or not out.is_file():
        binary = compile_binary(spec, major, digest=digest, force=force)
        package(spec, major, binary, out, digest=digest)
        _remove_stale(out, f"{spec.identifier}-fmi{major}-", ".fmu")
    return out


def _remove_stale(keep: Path, prefix: str, suffix: str) -> None:
    """Delete cached builds of the same model directory and version from older sources, once
    they are an hour old (another process may have just resolved the old path; best effort)."""
    now = time.time()
    for p in keep.parent.glob(prefix + "*" + suffix):
        if p != keep and len(p.name) == len(keep.name):
            try:
                if now - p.stat().st_mtime > STALE_AFTER_S:
                    p.unlink()
            except OSError:
                pass


__all__ = ["CompileError", "build_root", "compile_binary", "ensure_fmu", "fmi_header_dir", "fmi_major", "fmu_path",
           "package", "platform_dir", "source_hash", "token_from_hash", "write_sources"]
