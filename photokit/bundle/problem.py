"""The bundle problem: unknowns, observations, weights, control and priors (chapter 06).

A :class:`Problem` holds what is adjusted and what is observed; :func:`cost` is the objective
``0.5 * sum((r / sigma)^2)`` over image residuals and priors, the one cost definition of photokit's
adjustment engine (:mod:`photokit.engine`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import DegenerateConfigurationError, ShapeError, TooFewPointsError

__all__ = ["Problem", "cost", "prior_cost"]


def _shaped(a, dtype, shape, name, what):
    a = np.asarray(a, dtype)
    if a.size != int(np.prod(shape)):
        raise ShapeError(f"{name} must be {what} = {shape} for this problem, got shape {a.shape} (after changing "
                         "cameras or points with replace(), give the matching masks too).")
    return a.reshape(shape)


@dataclass
class Problem:
    """A bundle problem.

    The camera-side unknowns come in two blocks: ``cameras`` -- one row per image (its exterior
    orientation; for a rig, one row per epoch: the reference camera's pose) -- and the optional
    ``shared`` block -- rows shared by many images (the interior orientation of a camera in a
    self-calibration, the relative orientation of a rig camera in CRO-BBA).  Observation ``o`` sees
    the row ``cameras[cam_idx[o]]``, the row ``shared[shared_idx[o]]`` and the point
    ``points[pt_idx[o]]``; the model takes those rows and returns the Jacobian with respect to both
    blocks, side by side.

    Attributes
    ----------
    model : camera model (:class:`~photokit.bundle.models.BALModel`, :class:`CollinearityModel`,
        :class:`SelfCalibrationModel`, :class:`photokit.rig.RigModel`)
    cameras : (n_images, model.n_params) camera-side parameters (one row per image or epoch)
    points : (n_points, 3) object points
    cam_idx, pt_idx : (n_obs,) image (row of ``cameras``) and point of each observation
    obs : (n_obs, 2) measured image coordinates
    sigma : (n_obs,) standard deviation of each image coordinate (1 if None)
    camera_of_image : (n_images,) camera (interior orientation) of each image, for models that use it;
        also gives ``shared_idx`` when that is not given
    shared : (n_shared, model.n_shared) shared rows (``None`` for models without them)
    shared_idx : (n_obs,) shared row of each observation
    fixed_params : (n_images, n_params) bool, parameters held fixed
    fixed_shared : (n_shared, n_shared_params) bool, shared parameters held fixed
    fixed_points : (n_points,) bool, points held fixed (fixed control)
    prior_points : indices of points with a prior (weighted control); ``prior_X`` (k, 3) and
        ``prior_sigma`` (k, 3)
    prior_images : indices of images with a prior on their parameters (GNSS/INS: projection centre,
        attitude); ``prior_params`` (k, n_params) and ``prior_param_sigma`` (k, n_params), ``inf``
        where a parameter has no prior
    prior_shared, prior_shared_sigma : (n_shared, n_shared_params) a prior on the shared rows
        (a calibrated rig, a calibration certificate); ``inf`` sigma where there is none
    """

    model: object
    cameras: np.ndarray
    points: np.ndarray
    cam_idx: np.ndarray
    pt_idx: np.ndarray
    obs: np.ndarray
    sigma: np.ndarray | None = None
    camera_of_image: np.ndarray | None = None
    fixed_params: np.ndarray | None = None
    fixed_points: np.ndarray | None = None
    prior_points: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    prior_X: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    prior_sigma: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    prior_images: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    prior_params: np.ndarray | None = None
    prior_param_sigma: np.ndarray | None = None
    shared: np.ndarray | None = None
    shared_idx: np.ndarray | None = None
    fixed_shared: np.ndarray | None = None
    prior_shared: np.ndarray | None = None
    prior_shared_sigma: np.ndarray | None = None

    def __post_init__(self):
        from .models import CameraModel

        if not isinstance(self.model, CameraModel):
            raise ShapeError(f"model must implement photokit.bundle.models.CameraModel (n_params, n_shared, names, "
                             f"units, evaluate, centres); got {type(self.model).__name__}.")
        self.cameras = np.array(self.cameras, dtype=float)
        self.points = np.array(self.points, dtype=float)
        self.cam_idx = np.asarray(self.cam_idx, dtype=np.int64)
        self.pt_idx = np.asarray(self.pt_idx, dtype=np.int64)
        self.obs = np.asarray(self.obs, dtype=float)
        n_img, n_pt, n = len(self.cameras), len(self.points), len(self.obs)
        pc = self.model.n_params
        if self.cameras.shape != (n_img, pc):
            raise ShapeError(f"cameras must be (n_images, {pc}) for this model, got {self.cameras.shape}.")
        if self.points.ndim != 2 or self.points.shape[1] != 3:
            raise ShapeError(f"points must be (n_points, 3), got {self.points.shape}.")
        if self.obs.shape != (n, 2) or self.cam_idx.shape != (n,) or self.pt_idx.shape != (n,):
            raise ShapeError("obs (n, 2), cam_idx (n,) and pt_idx (n,) must describe the same n observations.")
        if n and (self.cam_idx.min() < 0 or self.cam_idx.max() >= n_img or self.pt_idx.min() < 0
                  or self.pt_idx.max() >= n_pt):
            raise ShapeError("an observation refers to an image or point that does not exist.")
        for name, arr in (("cameras", self.cameras), ("points", self.points), ("obs", self.obs)):
            if not np.all(np.isfinite(arr)):
                raise ShapeError(f"{name} holds NaN/inf values; repair or remove them first.")
        self.sigma = np.ones(n) if self.sigma is None else np.broadcast_to(np.asarray(self.sigma, float), (n,)).copy()
        if np.any(~(self.sigma > 0)):
            raise ShapeError("sigma must be positive (and finite) for every observation.")
        self.fixed_params = (np.zeros((n_img, pc), bool) if self.fixed_params is None
                             else _shaped(self.fixed_params, bool, (n_img, pc), "fixed_params", "(n_images, n_params)"))
        self.fixed_points = (np.zeros(n_pt, bool) if self.fixed_points is None
                             else _shaped(self.fixed_points, bool, (n_pt,), "fixed_points", "(n_points,)"))
        self.prior_points = np.asarray(self.prior_points, dtype=np.int64).reshape(-1)
        self.prior_X = np.asarray(self.prior_X, float).reshape(-1, 3)
        self.prior_sigma = np.asarray(self.prior_sigma, float).reshape(-1, 3)
        self.prior_images = np.asarray(self.prior_images, dtype=np.int64).reshape(-1)
        k = len(self.prior_images)
        self.prior_params = np.zeros((k, pc)) if self.prior_params is None else np.asarray(self.prior_params,
                                                                                           float).reshape(k, pc)
        self.prior_param_sigma = (np.full((k, pc), np.inf) if self.prior_param_sigma is None
                                  else np.asarray(self.prior_param_sigma, float).reshape(k, pc))
        if np.any(self.prior_param_sigma <= 0):
            raise ShapeError("prior_param_sigma must be positive (inf for 'no prior').")
        if len(self.prior_points) and (np.any(~(self.prior_sigma > 0)) or self.prior_X.shape != self.prior_sigma.shape
                                       or len(self.prior_X) != len(self.prior_points)):
            raise ShapeError("weighted control: prior_X and prior_sigma must be (k, 3) for the k prior_points, with "
                             "positive sigma (use fixed_points for error-free control).")
        if len(self.prior_points) and (self.prior_points.min() < 0 or self.prior_points.max() >= n_pt):
            raise ShapeError("prior_points refers to a point that does not exist.")
        self._check_shared(n)
        counts = np.bincount(self.pt_idx, minlength=n_pt)
        has_prior = np.zeros(n_pt, bool)
        has_prior[self.prior_points] = True
        free_unseen = np.flatnonzero((counts == 0) & ~self.fixed_points & ~has_prior)
        if free_unseen.size:
            raise ShapeError(f"{free_unseen.size} point(s) have no observation (first: {int(free_unseen[0])}); "
                             "remove them or fix them.")

    def check_determined(self) -> None:
        """Raise unless every unknown has equations to determine it (called by :func:`~photokit.bundle.solve`).

        An image, shared row or point with fewer observation equations than free unknowns is not
        determined: its Jacobian columns have fewer rows than columns, and damping would leave it at its
        initial values while its unknowns still counted in the redundancy.

        Raises
        ------
        DegenerateConfigurationError : a free point seen in one image only, an image with fewer
            equations than free parameters (none at all, or fewer than 3 points), a shared row that no
            observation uses
        TooFewPointsError : negative redundancy (more unknowns than equations)
        """
        n_img, n_pt = len(self.cameras), len(self.points)
        counts = np.bincount(self.pt_idx, minlength=n_pt)
        has_prior = np.zeros(n_pt, bool)
        has_prior[self.prior_points] = True
        few = np.flatnonzero((counts == 1) & ~self.fixed_points & ~has_prior)
        if few.size:
            raise DegenerateConfigurationError(
                f"{few.size} free point(s) are seen in one image only (first: point {int(few[0])}): one ray does not "
                "determine a point (2 equations, 3 unknowns). Remove them (a minimum of two rays), or make them "
                "control (fixed_points, or prior_points with a sigma).")
        rows = 2 * np.bincount(self.cam_idx, minlength=n_img)
        free_img = (~self.fixed_params).sum(axis=1)
        if len(self.prior_images):
            np.add.at(rows, self.prior_images, (np.isfinite(self.prior_param_sigma)
                                                & ~self.fixed_params[self.prior_images]).sum(axis=1))
        bad = np.flatnonzero(rows < free_img)
        if bad.size:
            i = int(bad[0])
            raise DegenerateConfigurationError(
                f"{bad.size} image(s) have fewer observation equations than free parameters (first: image {i}, "
                f"{rows[i]} equation(s) for {free_img[i]} unknowns{', no observation' if rows[i] == 0 else ''}): "
                "their orientation is not determined and would stay at its initial values. Remove the image, add "
                "observations (at least 3 points), fix its parameters, or give it a prior (GNSS/INS).")
        if self.shared.size:
            ns = len(self.shared)
            rows_s = 2 * np.bincount(self.shared_idx, minlength=ns)
            rows_s = rows_s + (np.isfinite(self.prior_shared_sigma) & ~self.fixed_shared).sum(axis=1)
            free_s = (~self.fixed_shared).sum(axis=1)
            bad = np.flatnonzero((rows_s == 0) & (free_s > 0))
            if bad.size:
                raise DegenerateConfigurationError(
                    f"shared row {int(bad[0])} (an interior orientation or a rig camera) has no observation: its "
                    "parameters are not determined. Remove it, fix it (fixed_shared) or give it a prior.")
        if self.redundancy < 0:
            raise TooFewPointsError(
                f"the block has {self.n_unknowns} unknowns but only {self.redundancy + self.n_unknowns} observation "
                f"equations (redundancy {self.redundancy} < 0): add observations or control, or fix parameters.")

    def _check_shared(self, n):
        ps = int(self.model.n_shared)
        if ps == 0:
            if self.shared is not None and np.size(self.shared):
                raise ShapeError("this model has no shared parameters; leave shared=None.")
            self.shared = np.zeros((0, 0))
            self.shared_idx = np.zeros(n, np.int64)
            self.fixed_shared = np.zeros((0, 0), bool)
            self.prior_shared = np.zeros((0, 0))
            self.prior_shared_sigma = np.zeros((0, 0))
            return
        if self.shared is None:
            raise ShapeError(f"this model needs shared rows (n_shared, {ps}): pass shared=...")
        self.shared = np.array(self.shared, dtype=float)
        if self.shared.ndim != 2 or self.shared.shape[1] != ps:
            raise ShapeError(f"shared must be (n_shared, {ps}) for this model, got {self.shared.shape}.")
        if not np.all(np.isfinite(self.shared)):
            raise ShapeError("shared holds NaN/inf values; repair them first.")
        ns = len(self.shared)
        if self.shared_idx is None:
            if self.camera_of_image is None:
                if ns != 1:
                    raise ShapeError("give shared_idx (or camera_of_image) to say which shared row each "
                                     "observation uses.")
                self.shared_idx = np.zeros(n, np.int64)
            else:
                self.shared_idx = np.asarray(self.camera_of_image, np.int64)[self.cam_idx]
        self.shared_idx = np.asarray(self.shared_idx, np.int64).reshape(-1)
        if self.shared_idx.shape != (n,):
            raise ShapeError(f"shared_idx must have one entry per observation ({n}), got {self.shared_idx.shape}.")
        if n and (self.shared_idx.min() < 0 or self.shared_idx.max() >= ns):
            raise ShapeError("an observation refers to a shared row that does not exist.")
        self.fixed_shared = (np.zeros((ns, ps), bool) if self.fixed_shared is None
                             else np.asarray(self.fixed_shared, bool).reshape(ns, ps))
        self.prior_shared = (self.shared.copy() if self.prior_shared is None
                             else np.asarray(self.prior_shared, float).reshape(ns, ps))
        self.prior_shared_sigma = (np.full((ns, ps), np.inf) if self.prior_shared_sigma is None
                                   else np.asarray(self.prior_shared_sigma, float).reshape(ns, ps))
        if np.any(~(self.prior_shared_sigma > 0)):
            raise ShapeError("prior_shared_sigma must be positive (inf for 'no prior').")

    @property
    def n_obs(self) -> int:
        return len(self.obs)

    @property
    def n_unknowns(self) -> int:
        return int((~self.fixed_params).sum() + (~self.fixed_shared).sum() + 3 * (~self.fixed_points).sum())

    @property
    def redundancy(self) -> int:
        n_cam_priors = int(np.isfinite(self.prior_param_sigma).sum())
        n_sh_priors = int((np.isfinite(self.prior_shared_sigma) & ~self.fixed_shared).sum())
        return int(2 * self.n_obs + 3 * len(self.prior_points) + n_cam_priors + n_sh_priors - self.n_unknowns)

    def replace(self, **changes) -> Problem:
        """A copy with some fields changed, validated again.

        Parameters
        ----------
        changes : field values (e.g. ``cameras=...``, ``sigma=...``); masks that no longer fit the new
            shapes must be given too (``fixed_params=None`` resets them)

        Returns
        -------
        Problem

        Raises
        ------
        ShapeError : a field that does not fit
        """
        import dataclasses

        return dataclasses.replace(self, **changes)

    def evaluate(self, cameras=None, points=None, shared=None, *, jacobians=True, rows=None):
        """Predictions and Jacobians of every observation (or of the observations ``rows``).

        Parameters
        ----------
        cameras, points, shared : the values (default: the problem's)
        jacobians : also return the Jacobians
        rows : slice, optional -- only these observations (a part of a threaded linearisation)

        Returns
        -------
        (uv, J_cam, J_X)
            (n_obs, 2) predictions; (n_obs, 2, q) the Jacobian with respect to the image row and then the
            shared row; (n_obs, 2, 3) with respect to the point (``None`` without ``jacobians``)
        """
        cameras = self.cameras if cameras is None else cameras
        points = self.points if points is None else points
        sl = slice(None) if rows is None else rows
        cam_idx, pt_idx = self.cam_idx[sl], self.pt_idx[sl]
        kw = {}
        if self.camera_of_image is not None:
            kw["camera"] = np.asarray(self.camera_of_image)[cam_idx]
        m = self.model
        if m.n_shared:
            shared = self.shared if shared is None else shared
            kw["shared"] = shared[self.shared_idx[sl]]
            if m.camera_is_shared_idx:  # a rig: the shared row names the camera
                kw["camera"] = self.shared_idx[sl]
        if m.needs_obs:
            kw["obs"] = self.obs[sl]
        if m.indexed:  # the model gathers per camera itself
            return self.model.evaluate(cameras, points[pt_idx], jacobians=jacobians, index=cam_idx, **kw)
        return self.model.evaluate(cameras[cam_idx], points[pt_idx], jacobians=jacobians, **kw)


def cost(problem: Problem, cameras=None, points=None, shared=None) -> float:
    """``0.5 * sum((r / sigma)^2)`` over image residuals and priors (the BAL/Ceres convention; the
    one cost definition of :mod:`photokit.engine`).

    Parameters
    ----------
    problem : the :class:`Problem`
    cameras, points, shared : the values to evaluate at (default: the problem's)

    Returns
    -------
    float
    """
    uv, _, _ = problem.evaluate(cameras, points, shared, jacobians=False)
    r = (problem.obs - uv) / problem.sigma[:, None]
    return 0.5 * float(np.sum(r * r)) + prior_cost(problem, cameras, points, shared)


def prior_cost(problem: Problem, cameras=None, points=None, shared=None) -> float:
    """The priors' part of :func:`cost`: weighted control, GNSS/INS priors, priors on shared rows.

    Parameters
    ----------
    problem : Problem; cameras, points, shared : the values (default: the problem's)

    Returns
    -------
    float
    """
    c = 0.0
    if len(problem.prior_points):
        pts = problem.points if points is None else points
        d = (problem.prior_X - pts[problem.prior_points]) / problem.prior_sigma
        c += 0.5 * float(np.sum(d * d))
    if len(problem.prior_images):
        cams = problem.cameras if cameras is None else cameras
        d = (problem.prior_params - cams[problem.prior_images]) / problem.prior_param_sigma
        c += 0.5 * float(np.sum(d * d))
    if problem.shared.size:
        sh = problem.shared if shared is None else shared
        d = (problem.prior_shared - sh) / problem.prior_shared_sigma
        c += 0.5 * float(np.sum(d * d))
    return c
