#!/usr/bin/env python3
"""scipy's thin-plate spline on the scene of `cargo bench --bench plan`: fit
RBFInterpolator to the 5 control points and evaluate it at the 1,000 template
points. Prints the median of many runs in microseconds."""
import math
import sys
import timeit

import numpy as np
from scipy.interpolate import RBFInterpolator


def reach(n):
    t = np.arange(n) / (n - 1)
    return np.stack([20.0 + 230.0 * t, 200.0 - 140.0 * t - 40.0 * np.sin(math.pi * t)], axis=1)


def scene():
    template = reach(1000)
    c, s = math.cos(0.2) * 1.1, math.sin(0.2) * 1.1

    def moved(p):
        return np.array([c * p[0] - s * p[1] + 30.0, s * p[0] + c * p[1] - 40.0])

    corners = [(240.0, 50.0), (260.0, 50.0), (260.0, 70.0), (240.0, 75.0)]
    src = [np.array(p) for p in corners]
    dst = [moved(p) + np.array([0.0, 2.0 * i]) for i, p in enumerate(src)]
    src.append(template[0])
    dst.append(moved(template[0]) + np.array([-5.0, 3.0]))
    return template, np.array(src), np.array(dst)


def main():
    template, src, dst = scene()

    def fit_and_warp():
        return RBFInterpolator(src, dst, kernel="thin_plate_spline")(template)

    # the warp passes through its control points, as mimic's does
    assert np.allclose(RBFInterpolator(src, dst, kernel="thin_plate_spline")(src), dst, atol=1e-6)
    runs = [timeit.timeit(fit_and_warp, number=200) / 200 for _ in range(15)]
    print(f"scipy {__import__('scipy').__version__} RBFInterpolator thin_plate_spline, fit + warp 1000 points, 5 control points: "
          f"{sorted(runs)[len(runs) // 2] * 1e6:.1f} us (median of 15 x 200)")


if __name__ == "__main__":
    sys.exit(main())
