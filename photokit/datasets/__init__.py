"""Small published reference datasets shipped with photokit (inputs only; see README.md here).

>>> "nist_strd_lls_norris_longley" in available() and "vgg_merton1" in available()
True
"""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["path", "load_json", "available", "load_merton", "resection_sample"]

_HERE = Path(__file__).resolve().parent


def available() -> list[str]:
    """Names of the shipped datasets."""
    return sorted([p.stem for p in _HERE.glob("*.json")] + [p.name for p in _HERE.iterdir() if p.is_dir()
                                                             and not p.name.startswith("__")])


def path(name: str) -> Path:
    """Path of a shipped dataset file (``name`` with or without ``.json``) or folder."""
    p = _HERE / name
    if not p.is_dir():
        p = _HERE / (name if name.endswith(".json") else f"{name}.json")
    if not p.exists():
        raise FileNotFoundError(f"no dataset {name!r}; available: {', '.join(available())}")
    return p


def load_json(name: str):
    """The parsed JSON of a shipped dataset."""
    return json.loads(path(name).read_text(encoding="utf-8"))


def load_merton() -> dict:
    """The Oxford VGG Merton College I views: ``P`` (list of three 3x4), ``corners`` (list of
    ``(n_i, 2)`` pixel arrays), ``X`` (717, 3) VGG's 3D points and ``index`` (717, 3) of 0-based
    corner indices per view, -1 where the point is not seen.  Pixels: (0, 0) = centre of the
    top-left pixel, x right, y down; ``x ~ P [X; 1]``."""
    import numpy as np

    d = path("vgg_merton1")
    P = [np.loadtxt(d / f"{i:03d}.P") for i in (1, 2, 3)]
    corners = [np.loadtxt(d / f"{i:03d}.corners") for i in (1, 2, 3)]
    X = np.loadtxt(d / "p3d")
    text = (d / "nview-corners").read_text().splitlines()
    rows = [ln.split() for ln in text if ln.strip() and not ln.startswith("#")]
    index = np.array([[int(v) if v != "*" else -1 for v in r] for r in rows])
    return {"P": P, "corners": corners, "X": X, "index": index}


def resection_sample(name: str) -> dict:
    """A resection sample as arrays: ``x`` (N, 2) mm, ``X`` (N, 3), ``c``, ``names`` and the raw JSON.

    ``name`` is one of ``dewitt_resect_sample``, ``wolf_resection_4pt``, ``mikhail_resection_jeffwalton``,
    ``cn_textbook_resection_phi_omega_kappa``."""
    import numpy as np

    d = load_json(name)
    inp = d["input"]
    if "points" in inp and isinstance(inp["points"], list):
        pts = inp["points"]
        names = [p["name"] for p in pts]
        x = np.array([[p["x"], p["y"]] for p in pts])
        X = np.array([[p["X"], p["Y"], p["Z"]] for p in pts])
    else:
        rows = inp.get("points_name_x_y_X_Y_Z") or inp["points_x_y_X_Y_Z"]
        if isinstance(rows[0][0], str):
            names = [r[0] for r in rows]
            rows = [r[1:] for r in rows]
        else:
            names = [f"p{i + 1}" for i in range(len(rows))]
        arr = np.array(rows, dtype=float)
        x, X = arr[:, :2], arr[:, 2:]
    c = float(inp.get("f_mm", 152.222 if "mikhail" in name else np.nan))
    return {"x": x, "X": X, "c": c, "names": names, "raw": d}
