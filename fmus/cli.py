"""``cosim build``: build (or rebuild) FMUs from their C sources and optionally copy them out."""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from cosim.errors import CosimError
from cosim.fmubuild import ensure_fmu

from .registry import MODEL_DIRS


def register(subparsers) -> None:
    """Add the ``build`` subcommand to the ``cosim`` CLI."""
    p = subparsers.add_parser(
        "build",
        help="build FMUs from their C sources (cached; rebuilt when a source changes)",
        description="Build FMI 2.0 / 3.0 co-simulation FMUs from model directories. "
                    f"Known models: {', '.join(sorted(MODEL_DIRS))}; a path to a model "
                    "directory (with variables.py) works too.",
    )
    p.add_argument("models", nargs="*", default=["all"],
                   help="model names or model directories (default: all built-in models)")
    p.add_argument("--fmi", choices=("2", "3", "both"), default="both", help="FMI version(s) (default: both)")
    p.add_argument("--force", action="store_true", help="rebuild even if the cached FMU is up to date")
    p.add_argument("--out", type=Path, default=None, help="copy the built .fmu files into this directory")
    p.set_defaults(func=run)


def _entry_points() -> dict:
    """Other packages' built-in FMUs (``cosim.fmus`` entry points, e.g. cabin_controller)."""
    from importlib.metadata import entry_points

    return {ep.name: ep for ep in entry_points(group="cosim.fmus") if ep.name not in MODEL_DIRS}


def _builder(name: str, model_dir: Path | None, ep=None):
    def build(version: str, force: bool) -> Path:
        if model_dir is not None:
            return ensure_fmu(model_dir, version, force=force)
        return Path(ep.load()(fmi_version=version))  # builds on first use; cached by its owner
    return name, build


def _resolve(name: str, eps: dict):
    if name in MODEL_DIRS:
        return _builder(name, MODEL_DIRS[name])
    if name in eps:
        return _builder(name, None, eps[name])
    path = Path(name)
    if (path / "variables.py").is_file():
        return _builder(path.resolve().name, path)
    known = sorted(set(MODEL_DIRS) | set(eps))
    raise CosimError(f"unknown model {name!r}; use one of {', '.join(known)}, 'all', "
                     "or a model directory containing variables.py")


def run(args: argparse.Namespace) -> int:
    names = list(args.models) or ["all"]
    eps = _entry_points()
    targets = []
    for n in names:
        if n == "all":
            targets += [_builder(k, d) for k, d in MODEL_DIRS.items()]
            targets += [_builder(k, None, ep) for k, ep in eps.items()]
        else:
            targets.append(_resolve(n, eps))
    versions = {"2": ["2.0"], "3": ["3.0"], "both": ["2.0", "3.0"]}[args.fmi]
    if args.out is not None:
        if args.out.exists() and not args.out.is_dir():
            raise CosimError(f"--out {args.out} exists and is not a directory; pass a directory")
        args.out.mkdir(parents=True, exist_ok=True)
    for name, build in targets:
        for v in versions:
            path = build(v, args.force)
            if args.out is not None:
                dest = args.out / f"{name}{'' if v == '2.0' else '_fmi3'}.fmu"
                shutil.copyfile(path, dest)
                print(f"{name} FMI {v}: {dest}")
            else:
                print(f"{name} FMI {v}: {path}")
    return 0
