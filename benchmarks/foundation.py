"""Foundation benchmarks: import time, rotation batches, projection -- each against a peer.

Prints one line per case with photokit's time, the peer's and the ratio (photokit / peer).
"""

from __future__ import annotations

import subprocess
import sys
import timeit

import numpy as np


def best(stmt, number, repeat=7):
    return min(timeit.repeat(stmt, number=number, repeat=repeat)) / number


def import_time(n=7):
    code = "import time; t = time.perf_counter(); import photokit; print(time.perf_counter() - t)"
    times = [float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout)
             for _ in range(n)]
    code_np = "import time; t = time.perf_counter(); import numpy; print(time.perf_counter() - t)"
    base = [float(subprocess.run([sys.executable, "-c", code_np], capture_output=True, text=True, check=True).stdout)
            for _ in range(n)]
    return min(times), min(base)


def main():
    from scipy.spatial.transform import Rotation

    from photokit import camera as cam
    from photokit import collinearity as col
    from photokit import rotation as rot

    t_pk, t_np = import_time()
    print(f"import photokit: {t_pk * 1e3:7.1f} ms   (import numpy alone: {t_np * 1e3:.1f} ms; target < 300 ms)")

    rng = np.random.default_rng(0)
    for n in (1, 1000, 100_000):
        a = rng.uniform(-1, 1, (n, 3))
        t1 = best(lambda a=a: rot.opk_to_matrix(a[:, 0], a[:, 1], a[:, 2]), number=max(1, 20000 // n))
        t2 = best(lambda a=a: Rotation.from_euler("XYZ", a).as_matrix(), number=max(1, 20000 // n))
        print(f"opk_to_matrix     N={n:7d}: photokit {t1 * 1e6:10.1f} us  scipy {t2 * 1e6:10.1f} us  "
              f"ratio {t1 / t2:5.2f}")

    try:
        import cv2
    except ImportError:
        print("OpenCV not installed: projection peer skipped")
        return
    frame = cam.PixelFrame(width=10328, height=7760, pixel_size=0.0052)
    io = cam.InteriorOrientation(c=50.0, xp=0.03, yp=-0.02, distortion=cam.Distortion(k1=1e-5, p1=1e-6, p2=-2e-6))
    M = rot.opk_to_matrix(0.01, -0.02, 0.3)
    X0 = np.array([500.0, 500.0, 900.0])
    Rcv = cam.R_PG_TO_CV @ M
    rvec = cv2.Rodrigues(Rcv)[0]
    tvec = -Rcv @ X0
    K = io.pixel_K(frame)
    dist = io.distortion.to_opencv(io.c)
    for n in (100, 10_000, 1_000_000):
        X = np.column_stack([rng.uniform(200, 800, n), rng.uniform(250, 750, n), rng.uniform(0, 30, n)])
        reps = max(1, 200_000 // n)

        def ours(X=X):
            return frame.image_to_pixel(col.project(X, M, X0, io.c, io.xp, io.yp, distortion=io.distortion))

        def peer(X=X):
            return cv2.projectPoints(X, rvec, tvec, K, dist)[0]

        assert np.abs(ours() - peer().reshape(-1, 2)).max() < 1e-6
        t1, t2 = best(ours, reps, 5), best(peer, reps, 5)
        print(f"project+distort   N={n:7d}: photokit {t1 * 1e3:10.3f} ms  OpenCV {t2 * 1e3:10.3f} ms  "
              f"ratio {t1 / t2:5.2f}")


if __name__ == "__main__":
    main()
