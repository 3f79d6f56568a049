"""DBAT-style project folders (``case.json`` + mark/smart points + control), as in ``shared/refdata``.

A folder holds ``case.json`` (the camera, the pixel-to-image convention, the weights, the control
mode and the check points), the image measurements (``id, image, u, v`` in pixels, origin at the
top-left, v down) and the control file (``Id, Name, X, Y, Z, sigmaX, sigmaY, sigmaZ``).

:func:`read_dbat` converts the pixels to photogrammetric image coordinates by the folder's rule
(``x = u s - ppx``, ``y = -v s + ppy``), finds initial values the way DBAT does -- a space resection
of every image on its control points, then a forward intersection of every other point -- and
returns the :class:`~photokit.bundle.Problem` with the control weighted and the check points free.
A self-calibration project (``estimate_interior`` not empty, e.g. the camera-calibration demo) is
read with :class:`~photokit.bundle.SelfCalibrationModel`: the observations in the measurement frame
``(u s, -v s)``, one shared interior row ``(c, xp, yp, aspect, skew, k1, k2, k3, p1, p2)`` started from
the nominal values, DBAT's ``ppy`` being ``-yp`` of that frame, the parameters not listed in
``estimate_interior`` fixed.  Distortion: DBAT's correction model *adds* its correction,
``x_ideal = xbar + Delta_DBAT(xbar)``, photokit's ``model="correction"`` subtracts it
(``x_ideal = xbar - Delta(xbar)``, as :mod:`photokit.camera`), so ``k1..k3, p1, p2 = -(K1..K3, P1, P2)``;
:meth:`DBATProject.interior_dbat` converts back.  Initial poses come from resections with the nominal camera.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..bundle import INTERIOR_NAMES, CollinearityModel, Problem, SelfCalibrationModel
from ..errors import ShapeError, TooFewPointsError

__all__ = ["DBATProject", "read_dbat"]


@dataclass(frozen=True, eq=False)
class DBATProject:
    """A DBAT project as a bundle problem, with the names and control bookkeeping.

    ``point_ids`` / ``image_ids`` map rows to the folder's ids; ``control`` are the point rows with
    control coordinates ``control_X``; ``check`` the rows of the check points (estimated free) with
    their reference coordinates ``check_X``; ``dropped`` the ids of points seen in fewer than two
    images (they cannot be intersected).
    """

    problem: Problem
    image_ids: np.ndarray
    point_ids: np.ndarray
    control: np.ndarray
    control_X: np.ndarray
    check: np.ndarray
    check_X: np.ndarray
    dropped: np.ndarray
    case: dict
    pixel_size: float
    self_calibration: bool = False

    def interior_dbat(self, shared=None) -> dict:
        """The interior orientation in DBAT's terms and signs (``c, ppx, ppy, aspect, skew, K1..K3, P1, P2``)
        from shared row 0 of a self-calibration (``shared``: adjusted rows; default the initial)."""
        row = np.asarray(self.problem.shared if shared is None else shared)[0]
        d = dict(zip(INTERIOR_NAMES, row.tolist(), strict=True))
        # DBAT adds its correction (x_ideal = xbar + Delta_DBAT): its K, P are photokit's negated
        return {"c": d["c"], "ppx": d["xp"], "ppy": -d["yp"], "aspect": d["aspect"], "skew": d["skew"],
                "K1": -d["k1"], "K2": -d["k2"], "K3": -d["k3"], "P1": -d["p1"], "P2": -d["p2"]}

    def interior_dbat_std(self, std) -> dict:
        """Standard deviations of the interior orientation under DBAT's names (all positive).

        Parameters
        ----------
        std : (10,) array_like
            Standard deviations of a shared row (``Precision.std_shared[0]``), in the order of
            :data:`photokit.bundle.INTERIOR_NAMES`.

        Returns
        -------
        dict
            ``c, ppx, ppy, aspect, skew, K1..K3, P1, P2`` -> standard deviation (the sign changes of
            :meth:`interior_dbat` do not apply to a standard deviation).
        """
        sd = np.abs(np.asarray(std, float).reshape(-1))
        if sd.shape != (len(INTERIOR_NAMES),):
            raise ShapeError(f"std must hold the {len(INTERIOR_NAMES)} standard deviations of an interior row, "
                             f"got shape {np.shape(std)}.")
        return {k: float(abs(v)) for k, v in self.interior_dbat(sd[None, :]).items()}


def _table(path: Path) -> np.ndarray:
    rows = []
    for ln in path.read_text().splitlines():
        ln = ln.strip()
        if not ln or ln.startswith("#"):
            continue
        rows.append([v.strip() for v in ln.split(",")])
    return rows


def read_dbat(folder) -> DBATProject:
    """Read a DBAT-style folder and build the bundle problem with resection/intersection initial values."""
    from ..resection import resect
    from ..rotation import matrix_to_opk
    from ..triangulation import space_intersection

    folder = Path(folder)
    case_path = folder / "case.json"
    if not case_path.is_file():
        raise ShapeError(f"{folder} is not a DBAT-style project folder (no case.json).")
    case = json.loads(case_path.read_text())
    adj = case.get("adjustment", {})
    selfcal = bool(adj.get("estimate_interior"))
    cam = case["camera"] if "camera" in case else case.get("initial_values")
    if cam is None:
        raise ShapeError(f"{folder}/case.json has neither 'camera' nor 'initial_values': no interior orientation.")
    if "pixel_size_mm" in cam:
        s = float(cam["pixel_size_mm"])
    else:  # DBAT's camcal: the pixel height
        s = float(cam["sensor_mm"][1]) / float(cam["image_px"][1])
    c, ppx, ppy = float(cam["c_mm"]), float(cam["ppx_mm"]), float(cam["ppy_mm"])
    # observations (a list of files with a sigma each, or one file with the sigma in a column)
    specs = adj["observations"]
    specs = [specs] if isinstance(specs, dict) else specs
    ids, imgs, uv, sig = [], [], [], []
    for spec in specs:
        path = folder / spec["file"]
        head = " ".join(ln.lower() for ln in path.read_text().splitlines() if ln.startswith("#"))
        image_first = "columns: image" in head
        col = str(spec["sigma_px"])
        for r in _table(path):
            i_img, i_pt = (0, 1) if image_first else (1, 0)
            ids.append(int(r[i_pt]))
            imgs.append(int(r[i_img]))
            uv.append((float(r[2]), float(r[3])))
            sp = float(r[int(col.split()[-1]) - 1]) if col.startswith("column") else float(col)
            sig.append(sp * s)
    ids, imgs, uv, sig = np.array(ids), np.array(imgs), np.array(uv), np.array(sig)
    xy = np.column_stack([uv[:, 0] * s - ppx, -uv[:, 1] * s + ppy])
    # control
    ctrl_rows = _table(folder / adj["control"]["file"])
    ctrl = {int(r[0]): np.array([float(v) for v in r[2:8]] + [0.0] * (8 - len(r))) for r in ctrl_rows}
    check_ids = set(int(v) for v in adj.get("check_points", []))
    # points seen in >= 2 images
    image_ids = np.unique(imgs)
    point_ids_all, counts = np.unique(ids, return_counts=True)
    n_img_per_pt = {pid: len(set(imgs[ids == pid])) for pid in point_ids_all}
    keep = np.array([n_img_per_pt[p] >= 2 for p in point_ids_all])
    point_ids = point_ids_all[keep]
    dropped = point_ids_all[~keep]
    prow = {p: i for i, p in enumerate(point_ids)}
    irow = {k: i for i, k in enumerate(image_ids)}
    sel = np.isin(ids, point_ids)
    cam_idx = np.array([irow[k] for k in imgs[sel]])
    pt_idx = np.array([prow[p] for p in ids[sel]])
    obs, sigma = xy[sel], sig[sel]
    meas = np.column_stack([uv[:, 0] * s, -uv[:, 1] * s])[sel]  # the measurement frame (self-calibration)
    # initial values: resection of each image on its control points (check points excluded)
    ctrl_use = [p for p in ctrl if p not in check_ids]
    poses = np.zeros((len(image_ids), 6))
    for k, img in enumerate(image_ids):
        m = (imgs == img) & np.isin(ids, ctrl_use)
        if m.sum() < 4:
            raise TooFewPointsError(f"image {img} sees only {int(m.sum())} control points; DBAT's route (resection, "
                                    "then intersection) needs 4. Give initial values another way.")
        r = resect(xy[m], np.array([ctrl[p][:3] for p in ids[m]]), c)
        poses[k] = np.r_[matrix_to_opk(r.M), r.X0]
    # forward intersection, grouped by the set of images a point is seen in
    from ..rotation import opk_to_matrix

    Ms = [opk_to_matrix(*q[:3]) for q in poses]
    X = np.zeros((len(point_ids), 3))
    groups: dict = {}
    for j in range(len(point_ids)):
        key = tuple(sorted(set(cam_idx[pt_idx == j].tolist())))
        groups.setdefault(key, []).append(j)
    for key, members in groups.items():
        members = np.array(members)
        xs = []
        for k in key:
            rows = np.flatnonzero(cam_idx == k)
            lookup = {int(pt_idx[r]): r for r in rows}
            xs.append(obs[[lookup[int(j)] for j in members]])
        X[members] = space_intersection(xs, [Ms[k] for k in key], [poses[k, 3:] for k in key], c, min_angle=0.0).X
    control = np.array([prow[p] for p in ctrl_use if p in prow], dtype=int)
    control_X = np.array([ctrl[point_ids[i]][:3] for i in control])
    control_sig = np.array([ctrl[point_ids[i]][3:6] for i in control])
    check = np.array([prow[p] for p in sorted(check_ids) if p in prow], dtype=int)
    check_X = np.array([ctrl[point_ids[i]][:3] for i in check]).reshape(-1, 3)
    mode = adj["control"].get("mode", "weighted")
    fixed_points = None
    kw = {}
    if mode == "fixed":
        fixed_points = np.zeros(len(point_ids), bool)
        fixed_points[control] = True
        X[control] = control_X
    else:
        kw = {"prior_points": control, "prior_X": control_X, "prior_sigma": control_sig}
    if selfcal:
        unknown = set(adj["estimate_interior"]) - {"c", "ppx", "ppy", "aspect", "skew", "K1", "K2", "K3", "P1", "P2"}
        if unknown:
            raise ShapeError(f"{folder}: unknown interior parameter(s) {sorted(unknown)} in estimate_interior.")
        K = list(cam.get("K", [0, 0, 0])) + [0.0] * 3
        P = list(cam.get("P", [0, 0])) + [0.0] * 2
        skew = float(adj.get("fixed_interior", {}).get("skew", 0.0))
        # DBAT's correction is added, x_ideal = xbar + Delta_DBAT(xbar); photokit's correction model
        # subtracts it (x_ideal = xbar - Delta(xbar)), so the coefficients change sign
        row = np.array([c, ppx, -ppy, float(cam.get("aspect", 0.0)), skew, -K[0], -K[1], -K[2], -P[0], -P[1]],
                       float)
        dbat_names = ("c", "ppx", "ppy", "aspect", "skew", "K1", "K2", "K3", "P1", "P2")
        fixed_sh = np.array([[n not in adj["estimate_interior"] for n in dbat_names]])
        model = SelfCalibrationModel(rotation="opk", model="correction")
        problem = Problem(model=model, cameras=poses, points=X, cam_idx=cam_idx, pt_idx=pt_idx, obs=meas, sigma=sigma,
                          fixed_points=fixed_points, shared=row[None, :], shared_idx=np.zeros(len(meas), int),
                          fixed_shared=fixed_sh, **kw)
    else:
        model = CollinearityModel(c=np.array([c]), xp=np.array([0.0]), yp=np.array([0.0]))
        problem = Problem(model=model, cameras=poses, points=X, cam_idx=cam_idx, pt_idx=pt_idx, obs=obs, sigma=sigma,
                          fixed_points=fixed_points, **kw)
    return DBATProject(problem=problem, image_ids=image_ids, point_ids=point_ids, control=control,
                       control_X=control_X, check=check, check_X=check_X, dropped=dropped, case=case, pixel_size=s,
                       self_calibration=selfcal)
