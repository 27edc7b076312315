"""A pythonfmu FMU used in-process leaves no write into freed memory for the process's exit.

pythonfmu's binary keeps a global ``std::shared_ptr<PyState>``; at process exit a C++ static
destructor frees it and the binary's ``__attribute__((destructor))`` then assigns to the destroyed
pointer, decrementing a counter inside the freed block (valgrind: "Invalid read ... in
finalizePythonInterpreter" from ``_dl_fini``; glibc, now and then: "corrupted double-linked list"
after the tests passed). dlclose cannot help: glibc keeps the binary loaded (STB_GNU_UNIQUE
symbols). cosim.fmi releases that pointer through the binary's own ``finalizePythonInterpreter``
when it closes the binary and, for binaries still loaded, at interpreter exit; the pointer is then
null and the exit path has nothing to free twice.

The tests read the pointer where the exit path reads it: the binary's (local) symbol
``(anonymous namespace)::pyState``, from its symbol table (readelf) and its load address in
/proc/self/maps. Skipped where that symbol does not exist (another pythonfmu build).
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import cosim
from cosim import fmi

ROOT = Path(__file__).resolve().parents[1]
TP = ROOT / "examples" / "thirdparty"
SO = "binaries/linux64/CabPlantPy.so"
PYSTATE = "_ZN12_GLOBAL__N_17pyStateE"   # (anonymous namespace)::pyState in PySlaveInstance.cpp

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux") or shutil.which("readelf") is None,
                                reason="reads an ELF symbol table and /proc/self/maps")


@pytest.fixture(scope="module")
def pythonfmu_plant(tmp_path_factory) -> tuple[Path, int]:
    """The pythonfmu plant FMU and the offset of pyState in its binary."""
    dest = tmp_path_factory.mktemp("pythonfmu_exit")
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(TP / "pythonfmu_plant.py"), "-d",
                    str(dest)], check=True, stdout=subprocess.DEVNULL)
    fmu = dest / "CabPlantPy.fmu"
    with zipfile.ZipFile(fmu) as zf:
        zf.extract(SO, dest / "x")
    table = subprocess.run(["readelf", "-Ws", str(dest / "x" / SO)], capture_output=True, text=True,
                           check=True).stdout
    offsets = [int(f[1], 16) for f in (line.split() for line in table.splitlines()) if len(f) >= 8 and f[7] == PYSTATE]
    if not offsets:
        pytest.skip("this pythonfmu build has no (anonymous namespace)::pyState")
    return fmu, offsets[0]


def _loaded_copies() -> list[tuple[str, int]]:
    """(path, load address) of every CabPlantPy.so mapped in this process (its unzip folder may be gone)."""
    copies = []
    for line in Path("/proc/self/maps").read_text().splitlines():
        fields = line.split(maxsplit=5)
        if len(fields) == 6 and fields[2] == "00000000" and fields[5].replace(" (deleted)", "").endswith(SO):
            copies.append((fields[5].replace(" (deleted)", ""), int(fields[0].split("-")[0], 16)))
    return copies


def _py_state(base: int, offset: int) -> tuple[int, int]:
    """The shared_ptr's two words: the object and its control block (both 0 once released)."""
    words = (ctypes.c_uint64 * 2).from_address(base + offset)
    return words[0], words[1]


def _check_run(fmu: Path, offset: int, tmp_path: Path) -> None:
    before = {path for path, _ in _loaded_copies()}
    system = cosim.load_system(TP / "bump_20kmh_pythonfmu.toml")
    system.spec = system.spec.with_component("plant", fmu=str(fmu))
    result = system.run(stop_time=0.05, out=tmp_path / "out")
    assert result.complete and len(result.df) == 51
    new = [(path, base) for path, base in _loaded_copies() if path not in before]
    assert len(new) == 1, new   # closed, but still mapped: glibc keeps such a binary until exit
    assert _py_state(new[0][1], offset) == (0, 0)   # nothing left for the exit path to free twice


def _check_unclosed(fmu: Path, offset: int, tmp_path: Path) -> None:
    """An instance that is not freed (the library is never closed): the atexit hook releases the state."""
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(tmp_path / "fmu")
    binary = tmp_path / "fmu" / SO
    lib = fmi.FmiLibrary(binary, 2, fmu_name=fmu.name, entry=SO, platforms=["linux64"])
    assert str(binary) in fmi._RELEASE_AT_EXIT
    channel = fmi.LogChannel(lambda status, category, message: None, fmi.WARNING)
    from fmpy import read_model_description
    guid = read_model_description(str(fmu)).guid
    inst = lib.function("fmi2Instantiate")(b"plant", 1, guid.encode(), (tmp_path / "fmu" / "resources").as_uri().encode(),
                                           ctypes.byref(channel.fmi2_callbacks), False, False)
    assert inst
    base = dict(_loaded_copies())[str(binary)]
    assert _py_state(base, offset) != (0, 0)   # what the exit path would free twice
    fmi._release_at_exit()   # what atexit runs at interpreter exit
    assert _py_state(base, offset) == (0, 0)
    lib.function("fmi2FreeInstance")(inst)
    lib.close()
    channel.close()


def _in_fresh_process(check: str, fmu: Path, offset: int, tmp_path: Path) -> None:
    """Run ``check`` in a new interpreter: a long test session may have loaded copies of the binary
    already (glibc hands one back when a new file gets a deleted one's inode)."""
    code = (f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); import test_exporter_exit as t; "
            f"from pathlib import Path; t.{check}(Path({str(fmu)!r}), {offset}, Path({str(tmp_path)!r})); print('ok')")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0 and res.stdout.strip().endswith("ok"), res.stderr[-3000:]


def test_a_run_leaves_the_exporters_state_released(pythonfmu_plant, tmp_path):
    _in_fresh_process("_check_run", *pythonfmu_plant, tmp_path)


def test_a_binary_never_closed_is_released_at_exit(pythonfmu_plant, tmp_path):
    _in_fresh_process("_check_unclosed", *pythonfmu_plant, tmp_path)
