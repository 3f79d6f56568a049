"""Small published reference datasets shipped with photokit (inputs only; see README.md here).

>>> sorted(available())[:1]
['nist_strd_lls_norris_longley']
"""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["path", "load_json", "available"]

_HERE = Path(__file__).resolve().parent


def available() -> list[str]:
    """Names of the shipped datasets."""
    return sorted(p.stem for p in _HERE.glob("*.json"))


def path(name: str) -> Path:
    """Path of a shipped dataset file (``name`` with or without ``.json``)."""
    p = _HERE / (name if name.endswith(".json") else f"{name}.json")
    if not p.is_file():
        raise FileNotFoundError(f"no dataset {name!r}; available: {', '.join(available())}")
    return p


def load_json(name: str):
    """The parsed JSON of a shipped dataset."""
    return json.loads(path(name).read_text(encoding="utf-8"))
