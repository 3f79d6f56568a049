"""Matplotlib figures for the chapters (imports matplotlib; nothing in photokit imports this).

>>> import matplotlib; matplotlib.use("Agg")
>>> import matplotlib.pyplot as plt
>>> ax = plt.figure().add_subplot(projection="3d")
>>> _ = plot_frame(ax, np.eye(3), np.zeros(3))
"""

from __future__ import annotations

import matplotlib.pyplot as plt  # noqa: F401  (registers the 3d projection through mpl_toolkits)
import numpy as np

from .camera import InteriorOrientation, distortion_offset

__all__ = ["plot_frame", "plot_camera", "plot_distortion_field", "plot_image", "plot_residuals", "set_axes_equal"]


def plot_frame(ax, R, origin, *, length: float = 1.0, labels=("x", "y", "z"),
               colors=("tab:red", "tab:green", "tab:blue"), linestyle="-", label_prefix=""):
    """Draw a coordinate frame whose axes, in the plot's frame, are the *columns* of ``R``."""
    R = np.asarray(R, float)
    o = np.asarray(origin, float)
    ends = o + 1.15 * length * np.vstack([R.T, -R.T])
    ax.scatter(*ends.T, alpha=0.0)  # invisible: lets the axes autoscale to the frame (quiver does not)
    for i in range(3):
        d = R[:, i] * length
        ax.quiver(*o, *d, color=colors[i], linestyle=linestyle, arrow_length_ratio=0.12)
        ax.text(*(o + 1.1 * d), f"{label_prefix}{labels[i]}", color=colors[i])
    return ax


def plot_camera(ax, M, X0, c, format_size, *, scale: float = 1.0, color="k", label=None):
    """Draw a photogrammetric camera (centre ``X0``, attitude ``M``) as a pyramid to its image.

    The image corners ``(+-w/2, +-h/2, -c)`` of the camera frame are mapped to object space by
    ``X0 + scale * M.T @ corner``.
    """
    M = np.asarray(M, float)
    X0 = np.asarray(X0, float)
    w, h = format_size
    corners = np.array([[-w / 2, -h / 2, -c], [w / 2, -h / 2, -c], [w / 2, h / 2, -c], [-w / 2, h / 2, -c]])
    P = X0 + scale * corners @ M
    for p in P:
        ax.plot(*np.stack([X0, p]).T, color=color, lw=0.8)
    loop = np.vstack([P, P[:1]])
    ax.plot(*loop.T, color=color, lw=1.2, label=label)
    ax.plot(*np.stack([P[2], P[3]]).T, color="tab:orange", lw=2.0)  # top edge (+y) marked
    return ax


def plot_distortion_field(ax, io: InteriorOrientation, format_size, *, n: int = 15, exaggerate=None,
                          cmap="viridis"):
    """Quiver plot of the distortion displacement over the format (arrows scaled up to be seen)."""
    w, h = format_size
    gx, gy = np.meshgrid(np.linspace(-w / 2, w / 2, n), np.linspace(-h / 2, h / 2, n))
    xy = np.column_stack([gx.ravel(), gy.ravel()])
    d = distortion_offset(xy - [io.xp, io.yp], io.distortion)
    mag = np.hypot(d[:, 0], d[:, 1])
    if exaggerate is None:
        exaggerate = 0.06 * max(w, h) / max(mag.max(), 1e-300)
    q = ax.quiver(xy[:, 0], xy[:, 1], exaggerate * d[:, 0], exaggerate * d[:, 1], mag,
                  angles="xy", scale_units="xy", scale=1.0, cmap=cmap)
    ax.set_aspect("equal")
    ax.set_xlim(-0.6 * w, 0.6 * w)
    ax.set_ylim(-0.6 * h, 0.6 * h)
    ax.set_xlabel("x [image units]")
    ax.set_ylabel("y [image units]")
    return q, exaggerate


def plot_image(ax, xy, format_size, *, labels=None, **kw):
    """Image points in the photogrammetric frame (y up) with the format outline."""
    w, h = format_size
    ax.plot([-w / 2, w / 2, w / 2, -w / 2, -w / 2], [-h / 2, -h / 2, h / 2, h / 2, -h / 2], "k-", lw=1)
    xy = np.asarray(xy, float)
    ax.plot(xy[:, 0], xy[:, 1], "o", **({"ms": 4} | kw))
    if labels is not None:
        for (x, y), t in zip(xy, labels, strict=True):
            ax.annotate(str(t), (x, y), textcoords="offset points", xytext=(3, 3), fontsize=7)
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    return ax


def set_axes_equal(ax):
    """Equal scale on the three axes of a 3-D plot."""
    lims = np.array([ax.get_xlim3d(), ax.get_ylim3d(), ax.get_zlim3d()])
    centre = lims.mean(axis=1)
    r = 0.5 * np.max(lims[:, 1] - lims[:, 0])
    ax.set_xlim3d(centre[0] - r, centre[0] + r)
    ax.set_ylim3d(centre[1] - r, centre[1] + r)
    ax.set_zlim3d(centre[2] - r, centre[2] + r)
    return ax


def plot_residuals(ax, xy, residuals, *, exaggerate=None, format_size=None, color="tab:red", title=None):
    """Residual vectors of one image, drawn at their image points and exaggerated to be seen
    (the factor is returned and put in the title)."""
    xy = np.asarray(xy, float)
    v = np.asarray(residuals, float)
    span = np.ptp(xy, axis=0).max() if format_size is None else max(format_size)
    mag = np.hypot(v[:, 0], v[:, 1])
    if exaggerate is None:
        exaggerate = 0.05 * span / max(np.percentile(mag, 95), 1e-300)
    ax.plot(xy[:, 0], xy[:, 1], ".", ms=2, color="0.5")
    ax.quiver(xy[:, 0], xy[:, 1], exaggerate * v[:, 0], exaggerate * v[:, 1], angles="xy", scale_units="xy",
              scale=1.0, color=color, width=0.003)
    if format_size is not None:
        w, h = format_size
        ax.plot([-w / 2, w / 2, w / 2, -w / 2, -w / 2], [-h / 2, -h / 2, h / 2, h / 2, -h / 2], "k-", lw=0.8)
    ax.set_aspect("equal")
    ax.set_title(f"{title + ': ' if title else ''}residuals x {exaggerate:.0f}")
    return exaggerate
