"""Build the example FMUs next to this file with pythonfmu (FMI 2) and pythonfmu3 (FMI 3).

    python examples/oscillator/build.py
"""
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def build(dest: Path = HERE) -> list[Path]:
    dest.mkdir(parents=True, exist_ok=True)
    out = []
    for script, tool in (("position.py", "pythonfmu"), ("velocity.py", "pythonfmu3")):
        subprocess.run([sys.executable, "-m", tool, "build", "-f", str(HERE / script), "-d", str(dest)],
                       check=True, stdout=subprocess.DEVNULL)
        out.append(dest / (Path(script).stem + ".fmu"))
    return out


if __name__ == "__main__":
    for p in build():
        print(f"built {p}")
