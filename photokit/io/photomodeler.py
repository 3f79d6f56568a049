"""PhotoModeler export text ("Bundle Soln" export), the file DBAT's ``pm_import`` reads.

Layout (whitespace-separated; read by photokit's own parser):

* line 1: the title (``Bundle Soln PhotoModeler ...``);
* line 2: four numbers, the last two the image width and height in pixels;
* line 3: nine numbers (PhotoModeler's processing settings; not used);
* line 4: the camera -- ``c, xp, yp, format width, format height, K1, K2, K3, P1, P2`` (mm; the
  signs of DBAT: the correction is added); line 5 their precisions (not used);
* per image: ``i path``; ``i X Y Z kappa phi omega`` (degrees: the exterior orientation, angles
  last-to-first); ``i`` and six standard deviations; a blank line; ``i`` and the ten camera
  numbers; ``i`` and their precisions -- image ``i`` (0-based) is image ``i + 1`` of DBAT;
* the object points: ``id X Y Z sx sy sz``;
* the marks: ``i id x y sx sy`` (pixels, origin top-left, v down; ``sx`` the sigma); a mark of a
  point missing from the object-point table is not used (PhotoModeler did not process the point);
* further tables (PhotoModeler's bookkeeping) -- not used.

The control points come from a separate file (``id,label,x,y,z[,sxyz | ,sx,sy,sz]``, DBAT's
``ref/camcal-*.txt``): PhotoModeler's own object points are initial values only.  The pixel frame
is DBAT's: square pixels of the format height over the image height, DBAT's ``as`` starting at
``format width / (image width * pixel) - 1``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .dbat import DBAT_IO_NAMES, Camera, DBATProject, build_project, file_error
from .dbat_xml import read_text

__all__ = ["read_photomodeler", "read_control", "is_photomodeler", "CALIBRATION"]

#: What a camera calibration estimates by default (DBAT's camcal: every parameter but the skew).
CALIBRATION = ("c", "ppx", "ppy", "aspect", "K1", "K2", "K3", "P1", "P2")


def is_photomodeler(path) -> bool:
    """Whether ``path`` looks like a PhotoModeler export (a title line, then four numbers)."""
    try:
        lines = read_text(path).splitlines()[:2]
    except (ValueError, OSError, UnicodeDecodeError):
        return False
    if len(lines) < 2:
        return False
    try:
        [float(v) for v in lines[0].split()]
        return False  # a numeric first line: BAL, not PhotoModeler
    except ValueError:
        pass
    try:
        return len([float(v) for v in lines[1].split()]) == 4
    except ValueError:
        return False


def read_control(path) -> tuple:
    """A control file ``id,label,x,y,z[,sxyz | ,sx,sy,sz]`` (commas; ``#`` comments).

    Returns
    -------
    (control, labels)
        ``{id: (X, sigma or None)}`` (None: fixed control) and ``{id: label}``.
    """
    path = Path(path)
    control, labels = {}, {}
    for no, ln in enumerate(read_text(path).splitlines(), 1):
        s = ln.strip()
        if not s or s.startswith("#"):
            continue
        v = [t.strip() for t in s.split(",")]
        if len(v) not in (5, 6, 8):
            raise file_error(path, no, f"{len(v)} values", "write id,label,x,y,z (fixed control), "
                             "id,label,x,y,z,sxyz or id,label,x,y,z,sx,sy,sz (weighted)")
        try:
            X = np.array([float(t) for t in v[2:5]])
            sig = None if len(v) == 5 else np.broadcast_to(np.array([float(t) for t in v[5:]]), 3).copy()
            pid = int(v[0])
        except ValueError:
            raise file_error(path, no, f"{s!r} is not id,label,x,y,z[,sigma]", "write the id as an integer and "
                             "the coordinates as numbers") from None
        control[pid] = (X, sig)
        labels[pid] = v[1]
    return control, labels


def _nums(path, no, line, n=None):
    try:
        v = [float(t) for t in line.split()]
    except ValueError:
        raise file_error(path, no, f"{line.strip()!r} is not a row of numbers", "repair the export (PhotoModeler "
                         "'Bundle Soln' text, as DBAT's pm_import reads it)") from None
    if n is not None and len(v) != n:
        raise file_error(path, no, f"{len(v)} values where {n} are expected", "repair the export (PhotoModeler "
                         "'Bundle Soln' text, as DBAT's pm_import reads it)")
    return v


def read_photomodeler(path, control=None, *, estimate_interior=CALIBRATION, min_rays: int = 2,
                      initial: str = "prior") -> DBATProject:
    """Read a PhotoModeler export and a control file into the bundle problem (as DBAT's ``pm_import``).

    Parameters
    ----------
    path : the export text (or ``.bz2``)
    control : the control file (see :func:`read_control`); required -- PhotoModeler's object points
        carry no datum
    estimate_interior : DBAT names of the interior parameters to estimate (default: a calibration,
        every parameter but the skew); ``()`` keeps PhotoModeler's camera fixed
    min_rays : points (not control) seen in fewer images are left out
    initial : ``"prior"`` (PhotoModeler's exterior orientations and object points as initial values)
        or ``"resection"`` (DBAT's spatial resection and forward intersection)

    Raises
    ------
    ProjectFileError : a missing or malformed file (names the file, the line and the fix)
    """
    path = Path(path)
    if control is None:
        raise file_error(path, None, "no control file", "give the control points (id,label,x,y,z[,sigma]), e.g. "
                         "photokit adjust EXPORT.txt --control ref/camcal-fixed.txt")
    unknown = set(estimate_interior) - set(DBAT_IO_NAMES)
    if unknown:
        raise file_error(path, None, f"unknown interior parameter(s) {sorted(unknown)}",
                         f"use DBAT's names: {', '.join(DBAT_IO_NAMES)}")
    ctrl, labels = read_control(control)
    lines = read_text(path).splitlines()
    if len(lines) < 6:
        raise file_error(path, len(lines), "the file ends inside its header", "give the whole export")
    _, _, iw, ih = _nums(path, 2, lines[1], 4)
    io = _nums(path, 4, lines[3], 10)
    c, xp, yp, fw, fh = io[:5]
    pix = fh / ih
    camera = Camera(c=c, ppx=xp, ppy=yp, pixel=(pix, pix), image_px=(int(iw), int(ih)), K=tuple(io[5:8]),
                    P=tuple(io[8:10]), aspect=fw / (iw * pix) - 1.0, name=lines[0].strip())
    no = 5
    n = len(lines)

    def skip_blank(i):
        while i < n and not lines[i].strip():
            i += 1
        return i

    image_names, prior_eo = {}, {}
    i = skip_blank(no)
    while i < n:
        tok = lines[i].split()
        if len(tok) != 2:
            break
        try:
            k = int(tok[0])
            float(tok[1])
            break  # two numbers: not an image block
        except ValueError:
            pass
        image_names[k + 1] = Path(tok[1].replace("\\", "/")).name
        if i + 1 >= n:
            raise file_error(path, i + 1, "the image block ends early", "give the exterior orientation line")
        eo = _nums(path, i + 2, lines[i + 1], 7)
        X0, (kap, phi, om) = eo[1:4], eo[4:7]
        prior_eo[k + 1] = np.r_[np.deg2rad([om, phi, kap]), X0]
        i = skip_blank(i + 3)
        i = skip_blank(i + 2)  # the image's camera and its precisions
    points = {}
    while i < n and lines[i].strip():
        v = _nums(path, i + 1, lines[i])
        if len(v) != 7:
            break
        points[int(v[0])] = np.array(v[1:4])
        i += 1
    i = skip_blank(i)
    ids, imgs, uv, sig = [], [], [], []
    while i < n and lines[i].strip():
        v = _nums(path, i + 1, lines[i])
        if len(v) != 6:
            break
        if not v[4] > 0:
            raise file_error(path, i + 1, f"mark sigma {v[4]}", "give a positive sigma (pixels)")
        imgs.append(int(v[0]) + 1)
        ids.append(int(v[1]))
        uv.append(v[2:4])
        sig.append(v[4])
        i += 1
    # PhotoModeler exports marks of points it did not process too: a mark counts only when its point is
    # in the object-point table (as DBAT's pm_import reads the export)
    use = [j for j, pid in enumerate(ids) if pid in points]
    ignored = len(ids) - len(use)
    ids, imgs, uv, sig = ([a[j] for j in use] for a in (ids, imgs, uv, sig))
    if not image_names or not ids:
        raise file_error(path, i + 1, f"found {len(image_names)} image block(s) and {len(ids)} mark(s)",
                         "give a PhotoModeler 'Bundle Soln' export with images, object points and marks")
    case = {"name": lines[0].strip(), "input": str(path), "ctrl_file": str(control), "format": "photomodeler",
            "min_rays": min_rays, "ignored_marks": ignored}
    return build_project(ids=ids, imgs=imgs, uv=uv, sigma_px=sig, camera=camera, control=ctrl,
                         estimate_interior=estimate_interior, min_rays=min_rays, prior_eo=prior_eo, initial=initial,
                         initial_points=points, labels=labels, image_names=image_names, case=case, source=str(path))
