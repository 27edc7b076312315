"""The published cabin plant interface (entry point ``cosim.interfaces``: ``cabin_plant``)."""

from pathlib import Path

INTERFACE_FILE = Path(__file__).resolve().parent / "cabin_plant" / "interface.toml"


def cabin_plant_interface() -> Path:
    """Path of the interface TOML that `cosim check` and mappings use."""
    return INTERFACE_FILE
