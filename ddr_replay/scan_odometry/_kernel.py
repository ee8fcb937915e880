"""The per-iteration arithmetic of ``registration.register`` in one numba call (the KD-tree query stays in
scipy): line fits of the neighbours, robust weights, and the Gauss-Newton sums. Importing this module
compiles it, or loads it from numba's on-disk cache."""

from __future__ import annotations

import numba as nb
import numpy as np

njit = nb.njit(cache=True, fastmath=False, nogil=True)


@njit
def normal_equations(
    P, x, y, map_points, dist, idx, max_distance, kernel, H, g, r_out, w_out, point_fallback, flatness
):
    """Fill H (3, 3) and g (3,) for the points ``P`` (m, 2) at pose translation (x, y); returns how many
    residuals there are (``r_out`` / ``w_out`` get them and their weights, sized 2 m). A point whose
    three or more neighbours make no line (a corner, clutter) counts point-to-point (two residuals) with
    ``point_fallback``. ``flatness``: the largest ratio of the neighbours' spread across to along a line."""
    m, k = dist.shape
    for a in range(3):
        g[a] = 0.0
        for b in range(3):
            H[a, b] = 0.0
    used = 0
    for i in range(m):
        if not dist[i, 0] <= max_distance:
            continue
        cnt = 0
        cx = 0.0
        cy = 0.0
        for j in range(k):
            if dist[i, j] <= max_distance:
                cx += map_points[idx[i, j], 0]
                cy += map_points[idx[i, j], 1]
                cnt += 1
        if cnt < 3:
            continue  # isolated (a far, grazing beam): neither a line nor a trustworthy point
        cx /= cnt
        cy /= cnt
        sxx = 0.0
        syy = 0.0
        sxy = 0.0
        for j in range(k):
            if dist[i, j] <= max_distance:
                dx = map_points[idx[i, j], 0] - cx
                dy = map_points[idx[i, j], 1] - cy
                sxx += dx * dx
                syy += dy * dy
                sxy += dx * dy
        spread = np.sqrt((sxx - syy) ** 2 + 4.0 * sxy * sxy)
        small = 0.5 * (sxx + syy - spread)
        big = 0.5 * (sxx + syy + spread)
        if small > flatness * max(big, 1e-12):  # the neighbours do not lie on a line: point-to-point, or nothing
            if point_fallback:
                used = _point(P, i, x, y, map_points, idx[i, 0], kernel, H, g, r_out, w_out, used)
            continue
        # the normal: the eigenvector of the smaller eigenvalue, from whichever row is better conditioned
        ax, ay = sxy, small - sxx
        bx, by = small - syy, sxy
        na = ax * ax + ay * ay
        nb_ = bx * bx + by * by
        if na >= nb_:
            if na <= 0.0:
                continue
            inv = 1.0 / np.sqrt(na)
            nx, ny = ax * inv, ay * inv
        else:
            inv = 1.0 / np.sqrt(nb_)
            nx, ny = bx * inv, by * inv
        px = P[i, 0]
        py = P[i, 1]
        r = nx * (px - cx) + ny * (py - cy)
        j0 = nx
        j1 = ny
        j2 = ny * (px - x) - nx * (py - y)
        used = _row(j0, j1, j2, r, kernel, H, g, r_out, w_out, used)
    _symmetric(H)
    return used


@njit
def _symmetric(H):
    H[1, 0] = H[0, 1]
    H[2, 0] = H[0, 2]
    H[2, 1] = H[1, 2]


@njit
def _row(j0, j1, j2, r, kernel, H, g, r_out, w_out, used):
    """One residual r with Jacobian (j0, j1, j2), Geman-McClure weighted, into H (upper triangle) and g."""
    w = kernel * kernel / ((kernel + r * r) * (kernel + r * r))
    H[0, 0] += w * j0 * j0
    H[0, 1] += w * j0 * j1
    H[0, 2] += w * j0 * j2
    H[1, 1] += w * j1 * j1
    H[1, 2] += w * j1 * j2
    H[2, 2] += w * j2 * j2
    g[0] += w * j0 * r
    g[1] += w * j1 * r
    g[2] += w * j2 * r
    r_out[used] = r
    w_out[used] = w
    return used + 1


@njit
def _point(P, i, x, y, map_points, j, kernel, H, g, r_out, w_out, used):
    """Point-to-point rows of point i against map point j (upper triangle of H)."""
    px = P[i, 0]
    py = P[i, 1]
    for axis in range(2):
        if axis == 0:
            r = px - map_points[j, 0]
            j0, j1, j2 = 1.0, 0.0, -(py - y)
        else:
            r = py - map_points[j, 1]
            j0, j1, j2 = 0.0, 1.0, px - x
        used = _row(j0, j1, j2, r, kernel, H, g, r_out, w_out, used)
    return used
