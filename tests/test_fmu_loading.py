"""Loading FMUs as other tools ship them: every way an archive or binary can fail is one line, exit 2.

Damaged and hostile archives are made here from the stepper test FMU (tests/fmus/stepper.c):
binaries that do not load (not a library, another processor, 32-bit, a missing dependency),
a binary without the functions its interface needs, entry names zipped on Windows, absolute and
``..`` entries, symbolic links, malformed fmiVersion. Nothing may land outside the extraction folder.
Also: extraction folders of a killed run are removed by the next one, and only those.
"""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import socket
import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy
import pytest

from conftest import cosim_cli
from cosim.fmu import OWNER_MARKER, clean_stale_temp_dirs

HERE = Path(__file__).resolve().parent
_spec = importlib.util.spec_from_file_location("c_fmu", HERE / "fmus" / "c_fmu.py")
c_fmu = importlib.util.module_from_spec(_spec)
sys.modules["c_fmu"] = c_fmu
_spec.loader.exec_module(c_fmu)

BINARY = f"binaries/{fmpy.platform}/stepper2{fmpy.sharedLibraryExtension}"
SYSTEM = """[experiment]
stop = 0.1
step = 0.01
[components.s]
fmu = "s.fmu"
"""


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    return c_fmu.build_stepper(tmp_path_factory.mktemp("good"), 2)


def _rezip(src: Path, dest: Path, *, rename=None, replace: dict[str, bytes] | None = None,
           extra: list[tuple[zipfile.ZipInfo | str, bytes]] = ()) -> Path:
    """A copy of an FMU archive with entries renamed, replaced or added."""
    with zipfile.ZipFile(src) as a, zipfile.ZipFile(dest, "w") as b:
        for info in a.infolist():
            data = (replace or {}).get(info.filename, a.read(info))
            b.writestr(rename(info.filename) if rename else info.filename, data)
        for info, data in extra:
            b.writestr(info, data)
    return dest


def _run(tmp_path: Path, fmu: Path):
    if fmu != tmp_path / "s.fmu":
        (tmp_path / "s.fmu").write_bytes(fmu.read_bytes())
    (tmp_path / "system.toml").write_text(SYSTEM)
    return cosim_cli("run", "system.toml", "--out", "out", "--quiet", cwd=tmp_path)


def _one_line_error(proc, *needles: str) -> str:
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    if lines[-1:] == ["1 problem(s) found"]:   # found by validation: the same line, counted
        lines = lines[:-1]
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


def _so(good: Path) -> bytes:
    with zipfile.ZipFile(good) as z:
        return z.read(BINARY)


# ---- binaries that do not load -----------------------------------------------------------------

def test_not_a_library(tmp_path, good):
    fmu = _rezip(good, tmp_path / "s.fmu", replace={BINARY: b"this is not a shared library\n" * 20})
    _one_line_error(_run(tmp_path, fmu), "s.fmu: its binary", BINARY, "does not load", "invalid ELF header",
                    "not a shared library for this platform", f"platforms in the archive: {fmpy.platform}")


def test_binary_for_another_processor(tmp_path, good):
    so = bytearray(_so(good))
    so[18:20] = (183 if so[18:20] != (183).to_bytes(2, "little") else 62).to_bytes(2, "little")   # e_machine
    fmu = _rezip(good, tmp_path / "s.fmu", replace={BINARY: bytes(so)})
    _one_line_error(_run(tmp_path, fmu), "does not load", "built for another processor", "this machine is")


def test_32_bit_binary(tmp_path, good):
    so = bytearray(_so(good))
    so[4] = 1   # EI_CLASS: ELFCLASS32
    fmu = _rezip(good, tmp_path / "s.fmu", replace={BINARY: bytes(so)})
    _one_line_error(_run(tmp_path, fmu), "does not load", "wrong ELF class", "32-bit/64-bit")


def _binary_needing(tmp_path: Path, dep: str) -> bytes:
    """stepper.c linked against lib<dep>.so (built here, then kept out of the search path)."""
    (tmp_path / "dep.c").write_text("int cosim_test_dep(void) { return 1; }\n")
    subprocess.run(["gcc", "-shared", "-fPIC", "-o", str(tmp_path / f"lib{dep}.so"), str(tmp_path / "dep.c")],
                   check=True)
    out = tmp_path / "needs.so"
    subprocess.run(["gcc", *c_fmu.CFLAGS, "-DFMI_VERSION=2", f"-I{c_fmu.HEADERS}", "-o", str(out),
                    str(HERE / "fmus" / "stepper.c"), "-Wl,--no-as-needed", f"-L{tmp_path}", f"-l{dep}"], check=True)
    return out.read_bytes()


def test_missing_dependency(tmp_path, good):
    fmu = _rezip(good, tmp_path / "s.fmu", replace={BINARY: _binary_needing(tmp_path, "cosimtestdep")})
    _one_line_error(_run(tmp_path, fmu), "does not load", "libcosimtestdep.so: cannot open shared object file",
                    "not installed on this machine and not shipped with the FMU")


def test_dependency_shipped_but_not_found(tmp_path, good):
    so = _binary_needing(tmp_path, "cosimtestdep")
    lib = (tmp_path / "libcosimtestdep.so").read_bytes()
    fmu = _rezip(good, tmp_path / "s.fmu", replace={BINARY: so},
                 extra=[(f"binaries/{fmpy.platform}/libcosimtestdep.so", lib)])
    _one_line_error(_run(tmp_path, fmu), "is in the same binaries folder", "-rpath,'$ORIGIN'")


def test_binary_without_the_functions_of_its_interface(tmp_path, good):
    """A Model Exchange binary in a co-simulation FMU: no fmi2DoStep."""
    me = tmp_path / "me.so"
    subprocess.run(["gcc", *c_fmu.CFLAGS, "-DFMI_VERSION=2", f"-I{c_fmu.HEADERS}", "-o", str(me),
                    str(HERE / "fmus" / "me_stiff.c")], check=True)
    fmu = _rezip(good, tmp_path / "s.fmu", replace={BINARY: me.read_bytes()})
    _one_line_error(_run(tmp_path, fmu), "s.fmu: its binary does not export fmi2DoStep",
                    "which FMI 2 co-simulation needs")


# ---- archives ----------------------------------------------------------------------------------

def test_entry_names_zipped_on_windows_are_normalised(tmp_path, good):
    fmu = _rezip(good, tmp_path / "s.fmu", rename=lambda n: n.replace("/", "\\"))
    with zipfile.ZipFile(fmu) as z:
        assert any("\\" in n for n in z.namelist())
    proc = _run(tmp_path, fmu)
    assert proc.returncode == 0, proc.stderr
    assert json.loads((tmp_path / "out" / "result.json").read_text())["complete"] is True


@pytest.mark.parametrize("entry,words", [
    ("/tmp/cosim-escape-{tag}.txt", "points outside the FMU"),
    ("../cosim-escape-{tag}.txt", "points outside the FMU"),
    ("resources/../../cosim-escape-{tag}.txt", "points outside the FMU"),
    ("resources\\..\\..\\cosim-escape-{tag}.txt", "points outside the FMU"),
    ("C:/cosim-escape-{tag}.txt", "points outside the FMU"),
])
def test_entries_pointing_outside_are_refused_and_nothing_escapes(tmp_path, good, entry, words):
    tag = f"{os.getpid()}-{abs(hash(entry))}"
    entry = entry.format(tag=tag)
    fmu = _rezip(good, tmp_path / "s.fmu", extra=[(entry, b"escaped")])
    _one_line_error(_run(tmp_path, fmu), "s.fmu: archive entry", words, "re-zip the FMU with relative paths")
    escaped = [p for p in (Path("/tmp") / f"cosim-escape-{tag}.txt", tmp_path / f"cosim-escape-{tag}.txt",
                           Path(os.environ.get("TMPDIR", "/tmp")) / f"cosim-escape-{tag}.txt") if p.exists()]
    assert not escaped, escaped


def test_symbolic_link_entries_are_refused(tmp_path, good):
    link = zipfile.ZipInfo("resources/passwd")
    link.external_attr = (0o120777 << 16)   # S_IFLNK: the data is the link target
    fmu = _rezip(good, tmp_path / "s.fmu", extra=[(link, b"/etc/passwd")])
    _one_line_error(_run(tmp_path, fmu), "archive entry 'resources/passwd' is a symbolic link",
                    "does not extract links")


@pytest.mark.parametrize("version,words", [
    ('fmiVersion="2"', "declares fmiVersion '2', which is not an FMI version cosim knows"),
    ('fmiVersion="2.0.4"', "declares fmiVersion '2.0.4'"),
    ('fmiVersion="abc"', "declares fmiVersion 'abc'"),
    ("", "has no fmiVersion attribute"),
    ('fmiVersion="1.0"', "is an FMI 1.0 FMU"),
])
def test_malformed_fmi_version(tmp_path, good, version, words):
    with zipfile.ZipFile(good) as z:
        md = z.read("modelDescription.xml").decode()
    md = md.replace('fmiVersion="2.0"', version)
    fmu = _rezip(good, tmp_path / "s.fmu", replace={"modelDescription.xml": md.encode()})
    proc = cosim_cli("info", "s.fmu", cwd=tmp_path)
    _one_line_error(proc, "s.fmu", words)
    _one_line_error(_run(tmp_path, fmu), words)


def test_damaged_member_is_one_line(tmp_path, good):
    data = bytearray(good.read_bytes())
    with zipfile.ZipFile(good) as z:
        info = z.getinfo(BINARY)
    start = info.header_offset + 30 + len(info.filename) + len(info.extra) + 100
    data[start:start + 64] = bytes(64)   # corrupt the binary's compressed bytes (its CRC no longer matches)
    (tmp_path / "s.fmu").write_bytes(bytes(data))
    _one_line_error(_run(tmp_path, tmp_path / "s.fmu"), "s.fmu: the archive cannot be unpacked")


# ---- extraction folders of killed runs ---------------------------------------------------------

_HOLD = """import sys, time
from cosim.components import fmu_component
from cosim.fmu import load_fmu_info
c = fmu_component("s", load_fmu_info(sys.argv[1]))
c.instantiate(0.0, 1.0)
print(c._unzip_dir, flush=True)
time.sleep(120)
"""


def _holder(fmu: Path, tmp: Path) -> tuple[subprocess.Popen, Path]:
    """A process that extracted the FMU into a folder of ``tmp`` and then waits."""
    proc = subprocess.Popen([sys.executable, "-c", _HOLD, str(fmu)], stdout=subprocess.PIPE, text=True,
                            env={**os.environ, "TMPDIR": str(tmp)})
    folder = Path(proc.stdout.readline().strip())
    assert folder.parent == tmp and (folder / OWNER_MARKER).is_file(), folder
    return proc, folder


def test_stale_extraction_folders_of_a_killed_run_are_removed_and_only_those(tmp_path, good):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    killed, stale = _holder(good, tmp)
    alive, live = _holder(good, tmp)
    try:
        killed.send_signal(signal.SIGKILL)
        killed.wait(timeout=30)
        assert stale.is_dir()   # a killed run cannot clean up after itself
        # look-alikes that are not ours to remove
        unmarked = tmp / "cosim-fmu-other-1234"
        unmarked.mkdir()
        foreign = tmp / "cosim-fmu-elsewhere-5678"
        foreign.mkdir()
        (foreign / OWNER_MARKER).write_text(json.dumps({"tool": "cabin-cosim", "pid": killed.pid, "start": None,
                                                        "host": socket.gethostname() + "-other"}))
        other_tool = tmp / "other-tool-folder"
        other_tool.mkdir()
        # the next run (its first extraction) cleans up
        proc = subprocess.run([sys.executable, "-c", "import sys; from cosim.fmu import owned_temp_dir; "
                               "print(owned_temp_dir('probe'))"], capture_output=True, text=True, timeout=60,
                              env={**os.environ, "TMPDIR": str(tmp)})
        assert proc.returncode == 0, proc.stderr
        assert not stale.exists()
        assert live.is_dir() and unmarked.is_dir() and foreign.is_dir() and other_tool.is_dir()
        probe = Path(proc.stdout.strip())
        assert probe.is_dir()   # (whoever asks for a folder removes it; this probe exited without)
        assert clean_stale_temp_dirs(tmp) == [probe]
    finally:
        alive.kill()
        alive.wait()


def test_a_reused_pid_does_not_keep_a_stale_folder(tmp_path):
    """The marker records the process's start time: the same pid in a later process is not the owner."""
    folder = tmp_path / "cosim-fmu-reused-1"
    folder.mkdir()
    (folder / OWNER_MARKER).write_text(json.dumps({"tool": "cabin-cosim", "pid": os.getpid(), "start": 1,
                                                   "host": socket.gethostname()}))
    assert clean_stale_temp_dirs(tmp_path) == [folder] and not folder.exists()
