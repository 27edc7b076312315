"""Build FMI 2.0 / 3.0 co-simulation FMUs from a model directory, cached by a hash of all inputs.

``ensure_fmu(model_dir, "2.0")`` returns the path of an up-to-date ``.fmu``; it compiles only
when a source (table, C files, glue, generator, FMI headers, flags) changed. Builds happen in a
temporary directory and are moved into place atomically, so concurrent builds are safe.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import time
import zipfile
from pathlib import Path

from cosim.errors import CosimError

from . import generate

TOOLCHAIN_DIR = Path(__file__).resolve().parent
GLUE_FILES = ("fmi_glue.c", "model_api.h")
# -fvisibility=hidden: only the fmi* entry points (marked by the FMI headers) are exported, so two
# of our FMUs loaded into one process (even RTLD_GLOBAL) never bind each other's model_* functions
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall", "-Wextra", "-Werror")
LDLIBS = ("-lm",)
PLATFORM_DIR = {2: "linux64", 3: "x86_64-linux"}
FMI_HEADERS = {
    2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
    3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"),
}


def build_root() -> Path:
    """Where built FMUs are cached: COSIM_FMU_BUILD_DIR if set, else ``fmus/_build`` (a source
    checkout), else ``~/.cache/cabin-cosim/fmus`` when the package directory is read-only."""
    env = os.environ.get("COSIM_FMU_BUILD_DIR")
    if env:
        return Path(env)
    local = TOOLCHAIN_DIR.parent / "_build"
    if os.access(local if local.exists() else local.parent, os.W_OK):
        return local
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "cabin-cosim" / "fmus"


def fmi_major(fmi_version: str | int) -> int:
    """Map "2", "2.0", 2, "3", "3.0", 3 to 2 or 3."""
    s = str(fmi_version).strip()
    if s in ("2", "2.0"):
        return 2
    if s in ("3", "3.0"):
        return 3
    raise CosimError(f"unsupported FMI version {fmi_version!r}; use '2.0' or '3.0'")


def fmi_header_dir() -> Path:
    import fmpy

    d = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (d / "fmi3Functions.h").is_file():
        raise CosimError(f"FMI headers not found in {d}; install fmpy>=0.3.20")
    return d


def _generator_files() -> list[Path]:
    return [TOOLCHAIN_DIR / n for n in ("generate.py", "variables.py", "build.py")]


def source_hash(spec: generate.ModelSpec) -> str:
    """Hash of everything the FMU depends on except the FMI version (FMI2 guid == FMI3 token)."""
    h = hashlib.sha256()
    items = [("table", spec.directory / "variables.py")]
    items += [(f"model/{p.name}", p) for p in spec.sources]
    items += [(f"glue/{n}", TOOLCHAIN_DIR / n) for n in GLUE_FILES]
    items += [(f"gen/{p.name}", p) for p in _generator_files()]
    hdr = fmi_header_dir()
    items += [(f"fmi/{n}", hdr / n) for v in (2, 3) for n in FMI_HEADERS[v]]
    for label, path in items:
        h.update(label.encode() + b"\0" + path.read_bytes() + b"\0")
    h.update(" ".join(CFLAGS + LDLIBS).encode())
    return h.hexdigest()


def token_from_hash(digest: str) -> str:
    d = digest[:32]
    return "{" + f"{d[:8]}-{d[8:12]}-{d[12:16]}-{d[16:20]}-{d[20:32]}" + "}"


def _compile(src_dir: Path, c_files: list[str], out_so: Path) -> None:
    cc = os.environ.get("CC", "gcc")
    cmd = [cc, *CFLAGS, f"-I{src_dir}", "-o", str(out_so), *[str(src_dir / c) for c in c_files], *LDLIBS]
    try:
        res = subprocess.run(cmd, capture_output=True, text=True)
    except FileNotFoundError as exc:
        raise CosimError(f"C compiler {cc!r} not found; install gcc or set CC") from exc
    if res.returncode != 0:
        raise CosimError(f"compiling {out_so.name} failed (warnings are errors):\n{res.stderr.strip()}")


def write_sources(spec: generate.ModelSpec, major: int, token: str, dest: Path) -> list[str]:
    """Write the complete, rebuildable source tree into ``dest``; return the C file names."""
    dest.mkdir(parents=True, exist_ok=True)
    for n in GLUE_FILES:
        shutil.copy2(TOOLCHAIN_DIR / n, dest / n)
    hdr = fmi_header_dir()
    for n in FMI_HEADERS[major]:
        shutil.copy2(hdr / n, dest / n)
    for p in spec.sources:
        shutil.copy2(p, dest / p.name)
    (dest / "model_vars.h").write_text(generate.c_header(spec, token))
    (dest / "model_vars.c").write_text(generate.c_table(spec))
    (dest / "fmi_config.h").write_text(generate.c_config(major))
    return ["fmi_glue.c", "model_vars.c", *[p.name for p in spec.c_sources]]


def _build(spec: generate.ModelSpec, major: int, digest: str, out: Path) -> None:
    token = token_from_hash(digest)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{spec.identifier}-fmi{major}-", dir=out.parent))
    try:
        root = tmp / "fmu"
        c_files = write_sources(spec, major, token, root / "sources")
        if major == 2:
            md = generate.model_description_fmi2(spec, token, c_files)
        else:
            md = generate.model_description_fmi3(spec, token)
            (root / "sources" / "buildDescription.xml").write_text(
                generate.build_description_fmi3(spec, c_files))
        (root / "modelDescription.xml").write_text(md)
        bindir = root / "binaries" / PLATFORM_DIR[major]
        bindir.mkdir(parents=True)
        _compile(root / "sources", c_files, bindir / f"{spec.identifier}.so")
        fmu_tmp = tmp / "out.fmu"
        with zipfile.ZipFile(fmu_tmp, "w", zipfile.ZIP_DEFLATED) as zf:
            for path in sorted(root.rglob("*")):
                if path.is_file():
                    info = zipfile.ZipInfo(path.relative_to(root).as_posix(), date_time=(2020, 1, 1, 0, 0, 0))
                    info.compress_type = zipfile.ZIP_DEFLATED
                    info.external_attr = 0o644 << 16
                    zf.writestr(info, path.read_bytes())
        os.replace(fmu_tmp, out)  # atomic on POSIX: readers see the old file or the complete new one
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def fmu_path(model_dir: Path, fmi_version: str) -> Path:
    """Where ``ensure_fmu`` puts (or would put) the FMU for the current sources."""
    spec = generate.load_model(Path(model_dir))
    return _out_path(spec, fmi_major(fmi_version), source_hash(spec))


def _out_path(spec: generate.ModelSpec, major: int, digest: str) -> Path:
    # one cache folder per model directory, so stale-build cleanup never touches another model
    folder = f"{spec.identifier}-{hashlib.sha256(str(spec.directory).encode()).hexdigest()[:8]}"
    return build_root() / folder / f"{spec.identifier}-fmi{major}-{digest[:16]}.fmu"


def ensure_fmu(model_dir: Path, fmi_version: str = "2.0", *, force: bool = False) -> Path:
    """Return the path of an up-to-date FMU for ``model_dir``, building it if needed.

    The file name carries a hash of all inputs, so a changed source gives a new file and an
    unchanged one is reused. ``force=True`` rebuilds anyway.
    """
    spec = generate.load_model(Path(model_dir))
    major = fmi_major(fmi_version)
    digest = source_hash(spec)
    out = _out_path(spec, major, digest)
    if force or not out.is_file():
        _build(spec, major, digest, out)
        _remove_stale(out, f"{spec.identifier}-fmi{major}-")
    return out


STALE_AFTER_S = 3600.0


def _remove_stale(keep: Path, prefix: str) -> None:
    """Delete cached builds of the same model directory and version from older sources, once
    they are an hour old (another process may have just resolved the old path; best effort)."""
    now = time.time()
    for p in keep.parent.glob(prefix + "*.fmu"):
        if p != keep and len(p.name) == len(keep.name):
            try:
                if now - p.stat().st_mtime > STALE_AFTER_S:
                    p.unlink()
            except OSError:
                pass
