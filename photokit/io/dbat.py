"""DBAT-style project folders (``case.json`` + mark/smart points + control), as in ``shared/refdata``.

A folder holds ``case.json`` (the camera, the pixel-to-image convention, the weights, the control
mode and the check points), the image measurements (``id, image, u, v`` in pixels, origin at the
top-left, v down) and the control file (``Id, Name, X, Y, Z, sigmaX, sigmaY, sigmaZ``).

:func:`read_dbat` converts the pixels to photogrammetric image coordinates by the folder's rule
(``x = u s - ppx``, ``y = -v s + ppy``), finds initial values the way DBAT does -- a space resection
of every image on its control points, then a forward intersection of every other point -- and
returns the :class:`~photokit.bundle.Problem` with the control weighted and the check points free.
A point seen in fewer than two images is left out unless it is control: a weighted control point
seen in one image is kept, as DBAT keeps it (2 image equations and 3 prior equations for its 3
unknowns; point 403 of the Strasbourg block).  :func:`build_project` is the one builder: the folder
reader, the DBAT XML reader (:mod:`photokit.io.dbat_xml`) and the PhotoModeler reader
(:mod:`photokit.io.photomodeler`) all end there.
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
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..bundle import INTERIOR_NAMES, CollinearityModel, Problem, SelfCalibrationModel
from ..errors import ShapeError, TooFewPointsError

__all__ = ["DBATProject", "read_dbat", "build_project", "Camera", "ProjectFileError", "DBAT_IO_NAMES"]


@dataclass(frozen=True, eq=False)
class DBATProject:
    """A DBAT project as a bundle problem, with the names and control bookkeeping.

    ``point_ids`` / ``image_ids`` map rows to the folder's ids; ``control`` are the point rows with
    control coordinates ``control_X``; ``check`` the rows of the check points (estimated free) with
    their reference coordinates ``check_X``; ``dropped`` the ids of points left out: seen in fewer
    than ``min_rays`` images and not control.  ``camera`` is the (nominal) :class:`Camera`,
    ``labels`` the control labels, ``image_names`` the image file names, ``control_sigma`` the prior
    sigma of each control id (None: fixed), ``sigma_px`` the pixel sigma of each observation.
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
    camera: Camera | None = None
    labels: dict = field(default_factory=dict)
    image_names: dict = field(default_factory=dict)
    control_sigma: dict = field(default_factory=dict)
    source: str = ""
    estimate_interior: tuple = ()
    sigma_px: np.ndarray | None = None
    uv_px: np.ndarray | None = None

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


class ProjectFileError(ShapeError):
    """A DBAT or PhotoModeler project file is missing or malformed; the message names the file, the
    line and the fix."""


def file_error(path, line, what: str, fix: str) -> ProjectFileError:
    """A :class:`ProjectFileError` naming ``path``, ``line`` (None: the whole file), what is wrong and the fix."""
    where = f"{path}" if line is None else f"{path}, line {line}"
    return ProjectFileError(f"{where}: {what}. Fix: {fix}")


@dataclass(frozen=True)
class Camera:
    """A DBAT camera: nominal or calibrated interior orientation in DBAT's terms and signs (mm).

    ``pixel`` is ``(width, height)`` of a pixel in mm; ``aspect`` is DBAT's off-unit aspect parameter
    (``as``, 0 for square pixels); ``K``, ``P`` DBAT's (added) correction coefficients; ``model`` DBAT's
    lens-distortion model number (3: the backward Brown model, the one photokit implements)."""

    c: float
    ppx: float
    ppy: float
    pixel: tuple
    image_px: tuple
    K: tuple = (0.0, 0.0, 0.0)
    P: tuple = (0.0, 0.0)
    aspect: float = 0.0
    skew: float = 0.0
    model: int = 3
    name: str = "camera"
    nK: int = 3
    nP: int = 2

    @property
    def sensor(self) -> tuple:
        return (self.image_px[0] * self.pixel[0], self.image_px[1] * self.pixel[1])


DBAT_IO_NAMES = ("c", "ppx", "ppy", "aspect", "skew", "K1", "K2", "K3", "P1", "P2")


def _intersect(groups_of, cam_idx, pt_idx, obs, poses, c, X, todo):
    """Forward intersection of the points ``todo`` from the oriented images (NaN rows of ``poses``: not oriented)."""
    from ..rotation import opk_to_matrix
    from ..triangulation import space_intersection

    ok = np.isfinite(poses[:, 0])
    groups: dict = {}
    for j in todo:
        key = tuple(sorted(k for k in groups_of[j] if ok[k]))
        if len(key) >= 2:
            groups.setdefault(key, []).append(j)
    Ms = {k: opk_to_matrix(*poses[k, :3]) for k in np.flatnonzero(ok)}
    done = []
    for key, members in groups.items():
        members = np.array(members)
        xs = []
        for k in key:
            rows = np.flatnonzero(cam_idx == k)
            lookup = {int(pt_idx[r]): r for r in rows}
            xs.append(obs[[lookup[int(j)] for j in members]])
        X[members] = space_intersection(xs, [Ms[k] for k in key], [poses[k, 3:] for k in key], c, min_angle=0.0).X
        done += members.tolist()
    return done


def build_project(*, ids, imgs, uv, sigma_px, camera: Camera, control: dict, check: dict | None = None,
                  check_sigma: dict | None = None,
                  estimate_interior=(), min_rays: int = 2, prior_eo: dict | None = None, initial: str = "resection",
                  initial_points: dict | None = None, datum: str = "control", ref_cam=None, estimate_eo: bool = True,
                  labels: dict | None = None, image_names: dict | None = None, case: dict | None = None,
                  source: str = "") -> DBATProject:
    """The bundle problem of a DBAT project from its parts (the readers of folders, DBAT XML files and
    PhotoModeler exports all end here).

    Parameters
    ----------
    ids, imgs : (n,) point and image id of each measurement; uv : (n, 2) pixels (origin top-left, v down);
    sigma_px : (n,) standard deviation of each coordinate in pixels
    camera : :class:`Camera` (nominal values for a self-calibration)
    control : ``{id: (X (3,), sigma (3,) or None)}`` -- weighted control with a sigma, fixed without
    check : ``{id: X (3,)}`` check points (estimated free, compared to ``X``); ``check_sigma`` their
        stated sigma (``{id: (3,)}``, reported only)
    estimate_interior : DBAT names (``c, ppx, ppy, aspect, skew, K1..K3, P1, P2``) estimated; empty: IO fixed
    min_rays : points (not control) seen in fewer images are left out (DBAT's ``check_ray_count``);
        a control point is kept with one ray (weighted: 2 + 3 equations for 3 unknowns)
    prior_eo : ``{image id: (omega, phi, kappa [rad], X0, Y0, Z0)}`` loaded exterior orientations
    initial : ``"resection"`` (DBAT's ``spatial_resection`` on the control, then ``forward_intersection``;
        images with fewer than 4 control points are resected on intersected points) or ``"prior"``
        (the loaded EO, then the intersection)
    initial_points : ``{id: X}`` loaded object points (used where given, e.g. a PhotoModeler export)
    datum : ``"control"`` (fixed or weighted control) or ``"depend"`` (DBAT's dependent relative
        orientation: the EO of image ``ref_cam`` (default the first) fixed, and the projection-centre
        coordinate with the largest offset to it, over all images, fixed)
    """
    from ..resection import resect
    from ..rotation import matrix_to_opk

    check = dict(check or {})
    ids, imgs = np.asarray(ids, int), np.asarray(imgs, int)
    uv, sigma_px = np.asarray(uv, float).reshape(-1, 2), np.asarray(sigma_px, float).reshape(-1)
    sw, sh = float(camera.pixel[0]), float(camera.pixel[1])
    ctrl_ids = [p for p in control if p not in check]
    n_img_per_pt: dict = {}
    for p, i in zip(ids.tolist(), imgs.tolist(), strict=True):
        n_img_per_pt.setdefault(p, set()).add(i)
    point_ids_all = np.array(sorted(n_img_per_pt), dtype=int)
    ctrl_set = set(ctrl_ids)
    keep = np.array([len(n_img_per_pt[p]) >= (1 if p in ctrl_set else min_rays) for p in point_ids_all], bool)
    point_ids, dropped = point_ids_all[keep], point_ids_all[~keep]
    prow = {int(p): i for i, p in enumerate(point_ids)}
    image_ids = np.unique(imgs[np.isin(ids, point_ids)])
    irow = {int(k): i for i, k in enumerate(image_ids)}
    sel = np.isin(ids, point_ids)
    cam_idx = np.array([irow[int(k)] for k in imgs[sel]], dtype=int)
    pt_idx = np.array([prow[int(p)] for p in ids[sel]], dtype=int)
    u, v = uv[sel, 0], uv[sel, 1]
    obs = np.column_stack([u * sw - camera.ppx, -v * sh + camera.ppy])  # nominal image coordinates (mm)
    meas = np.column_stack([u * sw, -v * sh])  # DBAT's measurement frame (self-calibration)
    sigma = sigma_px[sel] * sh
    n_img, n_pt = len(image_ids), len(point_ids)
    X = np.full((n_pt, 3), np.nan)
    for p in ctrl_ids:
        if p in prow:
            X[prow[p]] = control[p][0]
    for p, x in (initial_points or {}).items():
        if p in prow and p not in ctrl_set:
            X[prow[p]] = x
    groups_of = [set() for _ in range(n_pt)]
    for k, j in zip(cam_idx.tolist(), pt_idx.tolist(), strict=True):
        groups_of[j].add(k)
    poses = np.full((n_img, 6), np.nan)
    if initial == "prior":
        missing = [int(k) for k in image_ids if int(k) not in (prior_eo or {})]
        if missing:
            raise ShapeError(f"initial EO 'loaded' but no prior EO for image(s) {missing[:5]}: give a prior EO file "
                             "(<prior_eo>) with every image, or use spatial_resection.")
        for k in image_ids:
            poses[irow[int(k)]] = prior_eo[int(k)]
    elif initial == "resection":
        for _ in range(n_img + 1):
            known = np.isfinite(X[:, 0])
            todo_img = [k for k in range(n_img) if not np.isfinite(poses[k, 0])]
            if not todo_img:
                break
            progress = False
            for k in todo_img:
                m = (cam_idx == k) & known[pt_idx]
                if m.sum() >= 4:
                    r = resect(obs[m], X[pt_idx[m]], camera.c)
                    poses[k] = np.r_[matrix_to_opk(r.M), r.X0]
                    progress = True
            if not progress:
                k = todo_img[0]
                raise TooFewPointsError(
                    f"image {int(image_ids[k])} sees fewer than 4 control or intersected points: DBAT's route "
                    "(spatial_resection, then forward_intersection) cannot orient it. Give prior EO (<prior_eo> with "
                    "<eo>loaded</eo>) or more control.")
            free_unknown = [j for j in range(n_pt) if not np.isfinite(X[j, 0])]
            _intersect(groups_of, cam_idx, pt_idx, obs, poses, camera.c, X, free_unknown)
    else:
        raise ShapeError(f"initial must be 'resection' or 'prior', got {initial!r}.")
    todo = [j for j in range(n_pt) if not np.isfinite(X[j, 0])]
    if todo:
        _intersect(groups_of, cam_idx, pt_idx, obs, poses, camera.c, X, todo)
    bad = [int(point_ids[j]) for j in range(n_pt) if not np.isfinite(X[j, 0])]
    if bad:
        raise TooFewPointsError(f"{len(bad)} point(s) could not be intersected (first: {bad[0]}): they are not seen "
                                "in two oriented images. Raise min_rays or give initial values.")
    control_rows = np.array([prow[p] for p in ctrl_ids if p in prow], dtype=int)
    control_X = np.array([control[int(point_ids[i])][0] for i in control_rows], float).reshape(-1, 3)
    weighted = np.array([control[int(point_ids[i])][1] is not None for i in control_rows], bool)
    check_rows = np.array([prow[p] for p in sorted(check) if p in prow], dtype=int)
    check_X = np.array([check[int(point_ids[i])] for i in check_rows], float).reshape(-1, 3)
    fixed_points = np.zeros(n_pt, bool)
    fixed_points[control_rows[~weighted]] = True
    X[control_rows[~weighted]] = control_X[~weighted]
    kw = {}
    if weighted.any():
        w = control_rows[weighted]
        kw = {"prior_points": w, "prior_X": control_X[weighted],
              "prior_sigma": np.array([np.broadcast_to(np.asarray(control[int(point_ids[i])][1], float), 3)
                                       for i in w])}
    fixed_params = np.zeros((n_img, 6), bool) if estimate_eo else np.ones((n_img, 6), bool)
    if datum == "depend":
        ref = irow.get(int(image_ids[0] if ref_cam is None else ref_cam))
        if ref is None or n_img < 2:
            raise ShapeError(f"dependent relative orientation needs the reference image {ref_cam} and a second one.")
        # DBAT's rule: the base camera's EO and the coordinate with the largest offset to the base camera
        off = np.abs(poses[:, 3:] - poses[ref, 3:])
        other, axis = np.unravel_index(int(np.argmax(off)), off.shape)
        fixed_params[ref] = True
        fixed_params[other, 3 + axis] = True
    elif datum != "control":
        raise ShapeError(f"datum must be 'control' or 'depend', got {datum!r}.")
    est = set(estimate_interior)
    unknown = est - set(DBAT_IO_NAMES)
    if unknown:
        raise ShapeError(f"unknown interior parameter(s) {sorted(unknown)}; DBAT's are {', '.join(DBAT_IO_NAMES)}.")
    K = (list(camera.K) + [0.0] * 3)[:3]
    P = (list(camera.P) + [0.0] * 2)[:2]
    selfcal = bool(est) or any(K) or any(P) or camera.aspect != 0.0 or camera.skew != 0.0
    if selfcal:
        # DBAT adds its correction (x_ideal = xbar + Delta_DBAT(xbar)); photokit's correction model subtracts
        # it (x_ideal = xbar - Delta(xbar)), so the coefficients change sign; DBAT's ppy is -yp of this frame
        row = np.array([camera.c, camera.ppx, -camera.ppy, camera.aspect, camera.skew, -K[0], -K[1], -K[2], -P[0],
                        -P[1]], float)
        fixed_sh = np.array([[n not in est for n in DBAT_IO_NAMES]])
        model = SelfCalibrationModel(rotation="opk", model="correction")
        problem = Problem(model=model, cameras=poses, points=X, cam_idx=cam_idx, pt_idx=pt_idx, obs=meas, sigma=sigma,
                          fixed_points=fixed_points, fixed_params=fixed_params, shared=row[None, :],
                          shared_idx=np.zeros(len(meas), int), fixed_shared=fixed_sh, **kw)
    else:
        model = CollinearityModel(c=np.array([camera.c]), xp=np.array([0.0]), yp=np.array([0.0]))
        problem = Problem(model=model, cameras=poses, points=X, cam_idx=cam_idx, pt_idx=pt_idx, obs=obs, sigma=sigma,
                          fixed_points=fixed_points, fixed_params=fixed_params, **kw)
    return DBATProject(problem=problem, image_ids=image_ids, point_ids=point_ids, control=control_rows,
                       control_X=control_X, check=check_rows, check_X=check_X, dropped=dropped, case=case or {},
                       pixel_size=sh, self_calibration=selfcal, camera=camera, labels=dict(labels or {}),
                       image_names=dict(image_names or {}),
                       control_sigma={**dict(check_sigma or {}), **{p: control[p][1] for p in ctrl_ids}},
                       source=str(source), estimate_interior=tuple(n for n in DBAT_IO_NAMES if n in est),
                       sigma_px=sigma_px[sel], uv_px=uv[sel])


def _table(path: Path) -> list:
    rows = []
    for ln in path.read_text().splitlines():
        ln = ln.strip()
        if not ln or ln.startswith("#"):
            continue
        rows.append([v.strip() for v in ln.split(",")])
    return rows


def read_dbat(folder) -> DBATProject:
    """Read a DBAT-style folder and build the bundle problem with resection/intersection initial values."""
    folder = Path(folder)
    case_path = folder / "case.json"
    if not case_path.is_file():
        raise ShapeError(f"{folder} is not a DBAT-style project folder (no case.json).")
    case = json.loads(case_path.read_text())
    adj = case.get("adjustment", {})
    cam = case["camera"] if "camera" in case else case.get("initial_values")
    if cam is None:
        raise ShapeError(f"{folder}/case.json has neither 'camera' nor 'initial_values': no interior orientation.")
    if "pixel_size_mm" in cam:
        s = float(cam["pixel_size_mm"])
    else:  # DBAT's camcal: the pixel height
        s = float(cam["sensor_mm"][1]) / float(cam["image_px"][1])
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
            sig.append(float(r[int(col.split()[-1]) - 1]) if col.startswith("column") else float(col))
    mode = adj["control"].get("mode", "weighted")
    check_ids = set(int(v) for v in adj.get("check_points", []))
    control, check, check_sigma, labels = {}, {}, {}, {}
    for r in _table(folder / adj["control"]["file"]):
        pid, xyz = int(r[0]), np.array([float(v) for v in r[2:5]])
        labels[pid] = r[1]
        if pid in check_ids:
            check[pid] = xyz
            check_sigma[pid] = np.array([float(v) for v in r[5:8]]) if len(r) >= 8 else None
        else:
            control[pid] = (xyz, np.array([float(v) for v in r[5:8]]) if mode != "fixed" else None)
    K = list(cam.get("K", [0, 0, 0]))
    P = list(cam.get("P", [0, 0]))
    camera = Camera(c=float(cam["c_mm"]), ppx=float(cam["ppx_mm"]), ppy=float(cam["ppy_mm"]), pixel=(s, s),
                    image_px=tuple(int(v) for v in cam.get("image_px", (0, 0))), K=tuple(K), P=tuple(P),
                    aspect=float(cam.get("aspect", 0.0)),
                    skew=float(adj.get("fixed_interior", {}).get("skew", 0.0)))
    return build_project(ids=ids, imgs=imgs, uv=uv, sigma_px=sig, camera=camera, control=control, check=check,
                         check_sigma=check_sigma, estimate_interior=adj.get("estimate_interior", []), labels=labels,
                         case=case, source=str(folder))
