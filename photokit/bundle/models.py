r"""Camera models of the bundle: residuals and Jacobian blocks for a batch of observations.

A model maps, for every observation ``o``, the camera-side parameters (one row of ``cam``) and the
object point to predicted image coordinates, and returns the derivatives with respect to both --
vectorised over all observations, no Python loop.  Only the rotation's ``D R`` and the interior
block change between models (DESIGN: the camera model is pluggable by its rotation
parametrisation and interior model).

* :class:`BALModel` -- Bundle Adjustment in the Large: ``P = R(w) X + t``, ``p = -P[:2] / P[2]``,
  ``uv = f (1 + k1 |p|^2 + k2 |p|^4) p``; nine parameters per camera ``(w, t, f, k1, k2)``.
* :class:`CollinearityModel` -- the photogrammetric collinearity equations (chapter 02) with a known
  interior orientation per camera; six parameters per image ``(angles, X0)`` in the ``"opk"``
  (Wolf) or ``"euler"`` (CRO) parametrisation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..rotation import euler_jacobian, euler_to_matrix, opk_jacobian, opk_to_matrix, rotvec_to_matrix

__all__ = ["BALModel", "CollinearityModel", "rotvec_point_jacobian"]


def rotvec_point_jacobian(w, X, R=None):
    """``d (R(w) X) / d w`` for batches ``w, X`` (N, 3): ``-R [X]x J_r(w)`` with the right Jacobian
    ``J_r = I - (1 - cos a)/a^2 [w]x + (a - sin a)/a^3 [w]x^2`` (``-[X]x`` at ``w = 0``)."""
    w = np.asarray(w, float)
    X = np.asarray(X, float)
    R = rotvec_to_matrix(w) if R is None else R
    a = np.linalg.norm(w, axis=1)
    small = a < 1e-8
    a_ = np.where(small, 1.0, a)
    c1 = np.where(small, 0.5, (1 - np.cos(a_)) / a_**2)
    c2 = np.where(small, 1.0 / 6.0, (a_ - np.sin(a_)) / a_**3)
    W = _skew(w)
    Jr = np.eye(3) - c1[:, None, None] * W + c2[:, None, None] * (W @ W)
    return -R @ _skew(X) @ Jr


def _skew(v):
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


@dataclass(frozen=True)
class BALModel:
    """The BAL camera: parameters ``(w1, w2, w3, t1, t2, t3, f, k1, k2)`` per camera."""

    n_params: int = 9
    names: tuple = ("w1", "w2", "w3", "t1", "t2", "t3", "f", "k1", "k2")

    def predict(self, cam, X):
        """Predicted pixel coordinates ``(N, 2)``."""
        return self.evaluate(cam, X, jacobians=False)[0]

    def evaluate(self, cam, X, *, jacobians: bool = True):
        """``(uv, J_cam, J_X)`` for camera rows ``cam`` (N, 9) and points ``X`` (N, 3)."""
        w, t, f, k1, k2 = cam[:, 0:3], cam[:, 3:6], cam[:, 6], cam[:, 7], cam[:, 8]
        R = rotvec_to_matrix(w)
        P = (R @ X[:, :, None])[:, :, 0] + t
        z = P[:, 2]
        p = -P[:, :2] / z[:, None]
        q = np.sum(p * p, axis=1)
        r = 1.0 + k1 * q + k2 * q * q
        uv = (f * r)[:, None] * p
        if not jacobians:
            return uv, None, None
        n = len(X)
        drdq = k1 + 2 * k2 * q
        # d uv / d p = f (r I + 2 drdq p p')
        Dp = f[:, None, None] * (r[:, None, None] * np.eye(2) + 2 * drdq[:, None, None] * p[:, :, None] * p[:, None, :])
        dpdP = np.zeros((n, 2, 3))
        dpdP[:, 0, 0] = -1.0 / z
        dpdP[:, 1, 1] = -1.0 / z
        dpdP[:, 0, 2] = P[:, 0] / z**2
        dpdP[:, 1, 2] = P[:, 1] / z**2
        DP = Dp @ dpdP  # (n, 2, 3)
        Jc = np.empty((n, 2, 9))
        Jc[:, :, 0:3] = DP @ rotvec_point_jacobian(w, X, R)
        Jc[:, :, 3:6] = DP
        Jc[:, :, 6] = r[:, None] * p
        Jc[:, :, 7] = (f * q)[:, None] * p
        Jc[:, :, 8] = (f * q * q)[:, None] * p
        JX = DP @ R
        return uv, Jc, JX


@dataclass(frozen=True)
class CollinearityModel:
    """Photogrammetric collinearity with a known interior orientation per camera.

    Parameters per image: ``(a1, a2, a3, X0, Y0, Z0)`` with ``M = opk_to_matrix(a)`` (``"opk"``),
    ``euler_to_matrix(a)`` (``"euler"``) or ``rotvec_to_matrix(a)`` (``"axis-angle"``, a rotation
    vector; no gimbal lock).  Only ``D R`` changes between them.  ``c, xp, yp`` are ``(n_cameras,)`` arrays; each
    observation names its camera through ``camera_of_image``.
    """

    c: np.ndarray
    xp: np.ndarray
    yp: np.ndarray
    rotation: str = "opk"
    n_params: int = 6

    @property
    def names(self):
        a = ("r1", "r2", "r3") if self.rotation == "axis-angle" else ("omega", "phi", "kappa")
        return (*a, "X0", "Y0", "Z0")

    def _R(self, a):
        if self.rotation == "opk":
            return opk_to_matrix(a[:, 0], a[:, 1], a[:, 2]), opk_jacobian(a[:, 0], a[:, 1], a[:, 2])
        if self.rotation == "euler":
            return euler_to_matrix(a[:, 0], a[:, 1], a[:, 2]), euler_jacobian(a[:, 0], a[:, 1], a[:, 2])
        if self.rotation == "axis-angle":
            return rotvec_to_matrix(a), None
        raise ValueError(f"rotation must be 'opk', 'euler' or 'axis-angle', got {self.rotation!r}")

    def evaluate(self, cam, X, *, camera=None, jacobians: bool = True):
        """``(xy, J_pose, J_X)`` for image rows ``cam`` (N, 6), points ``X`` (N, 3) and the camera
        index of each observation ``camera`` (N,) (all 0 by default)."""
        n = len(X)
        k = np.zeros(n, int) if camera is None else camera
        c, xp, yp = np.asarray(self.c, float)[k], np.asarray(self.xp, float)[k], np.asarray(self.yp, float)[k]
        M, DM = self._R(cam[:, 0:3])
        D = X - cam[:, 3:6]
        UVW = (M @ D[:, :, None])[:, :, 0]
        U, V, W = UVW.T
        xy = np.column_stack([xp - c * U / W, yp - c * V / W])
        if not jacobians:
            return xy, None, None
        Dn = np.zeros((n, 2, 3))
        Dn[:, 0, 0] = -c / W
        Dn[:, 0, 2] = c * U / W**2
        Dn[:, 1, 1] = -c / W
        Dn[:, 1, 2] = c * V / W**2
        if DM is None:  # rotation vector: d(M D)/dr = -M [D]x J_r(r)
            dUVW = rotvec_point_jacobian(cam[:, 0:3], D, M)
        else:  # d UVW / d angles: columns (D' kron I3) DM  -> sum_j D_j DM[3j + i, a]
            dUVW = np.einsum("nj,njia->nia", D, DM.reshape(n, 3, 3, 3))
        Jc = np.empty((n, 2, 6))
        Jc[:, :, 0:3] = Dn @ dUVW
        Jc[:, :, 3:6] = -(Dn @ M)
        JX = Dn @ M
        return xy, Jc, JX
