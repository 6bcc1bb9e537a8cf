"""Compiled loops (numba) for the kernels whose numpy forms spend their time in temporaries.

Each kernel takes the arguments of its numpy reference and returns what it
returns; the reference stays the tested definition
(``tests/solver/test_compiled.py`` holds them equal on the same random
numbers). Importing numba costs 1.6-1.8 s here at load 5 (3.5-3.8 s at load
12), more than the whole solve of a small scene, so only a call big enough to
repay it imports this module (``geometry.COMPILED_POINTS``,
``importance_sources.COMPILED_LOCATE``); ``cache=True`` keeps the machine code
beside this file, so later processes load it instead of compiling it again.
"""
from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def _points_in_fans(v0, edges, cumulative, rows, u, v, pick, shrink, out):
    one, third = v0.dtype.type(1.0), v0.dtype.type(1.0 / 3.0)
    last = cumulative.shape[1] - 1
    for i in range(len(rows)):
        row, s = rows[i], shrink[i]
        total = cumulative[row, last]
        for j in range(u.shape[1]):
            a, b = u[i, j], v[i, j]
            if a + b > one:
                a, b = one - a, one - b
            a, b = (one - s) * a + s * third, (one - s) * b + s * third
            # the first fan triangle whose running area passes pick's share of the total
            share, t = pick[i, j] * total, 0
            for q in range(last + 1):
                t += share > cumulative[row, q]
            t = min(t, last)
            for d in range(3):
                out[i, j, d] = v0[row, d] + a * edges[row, t, d] + b * edges[row, t + 1, d]


def points_in_fans(v0, edges, cumulative, rows, u, v, pick, shrink):
    """``geometry.points_in_fans`` as one loop over the points.

    Parameters and returns as ``geometry.points_in_fans``.
    """
    out = np.empty((*u.shape, 3), v0.dtype)
    contiguous = (np.ascontiguousarray(a) for a in (v0, edges, cumulative, rows, u, v, pick,
                                                    shrink))
    _points_in_fans(*contiguous, out)
    return out


@numba.njit(cache=True, nogil=True)
def _clip_to_front(poly, point, normal, clipped, straddles):
    L, k = poly.shape[0], poly.shape[1]
    d = np.empty(k)
    candidate = np.empty((2 * k, 3))
    valid = np.empty(2 * k, np.bool_)
    for row in range(L):
        behind = False
        for j in range(k):
            d[j] = ((poly[row, j, 0] - point[row, 0]) * normal[row, 0]
                    + (poly[row, j, 1] - point[row, 1]) * normal[row, 1]
                    + (poly[row, j, 2] - point[row, 2]) * normal[row, 2])
            behind |= d[j] <= 0
        straddles[row] = behind
        if not behind:
            for q in range(2 * k):
                clipped[row, q] = poly[row, min(q, k - 1)]
            continue
        # clip_above_plane: each vertex if in front, then the cut of its edge if it crosses
        last = -1
        for j in range(k):
            nxt = j + 1 if j + 1 < k else 0
            crosses = (d[j] > 0) != (d[nxt] > 0)
            t = d[j] / (d[j] - d[nxt]) if crosses else d[j]
            for c in range(3):
                candidate[2 * j, c] = poly[row, j, c]
                candidate[2 * j + 1, c] = poly[row, j, c] + t * (poly[row, nxt, c]
                                                                 - poly[row, j, c])
            valid[2 * j], valid[2 * j + 1] = d[j] > 0, crosses
            last = 2 * j if d[j] > 0 else last
            last = 2 * j + 1 if crosses else last
        # a dropped row repeats the kept one before it, the leading ones the last kept
        at = max(last, 0)
        for q in range(2 * k):
            at = q if valid[q] else at
            clipped[row, q] = candidate[at]


def clip_to_front(poly, point, normal):
    """``form_factors.clip_to_front`` as one loop over the polygons.

    Parameters and returns as ``form_factors.clip_to_front``.
    """
    poly, point, normal = (np.ascontiguousarray(a, np.float64) for a in (poly, point, normal))
    clipped = np.empty((poly.shape[0], 2 * poly.shape[1], 3))
    straddles = np.empty(poly.shape[0], np.bool_)
    _clip_to_front(poly, point, normal, clipped, straddles)
    return clipped, straddles


@numba.njit(cache=True, nogil=True)
def _descend(first_child, inward, offset, node, points, todo):
    for i in todo:
        e, x, y, z = node[i], points[i, 0], points[i, 1], points[i, 2]
        while first_child[e] >= 0:
            first, best, pick = first_child[e], -np.inf, 0
            for c in range(4):
                low = np.inf
                for v in range(4):
                    q = 4 * (first + c) + v
                    # (x + z) + y: the numpy reference's order, so the same bits
                    low = min(low, inward[0, q] * x + inward[2, q] * z + inward[1, q] * y
                              - offset[q])
                # the first child of the largest minimum, as argmax
                if low > best or c == 0:
                    best, pick = low, c
            e = first + pick
        node[i] = e


def descend(first_child, inward, offset, node, points, todo):
    """``importance_sources._descend`` as one loop over the points.

    Parameters as ``importance_sources._descend``; ``node`` is overwritten.
    """
    out = np.ascontiguousarray(node)
    _descend(np.ascontiguousarray(first_child), np.ascontiguousarray(inward, np.float64),
             np.ascontiguousarray(offset, np.float64), out,
             np.ascontiguousarray(points, np.float64), np.ascontiguousarray(todo))
    node[...] = out


@numba.njit(cache=True, nogil=True)
def _smooth_rows(H, key, normal, points, reach, radius, alike, out):
    rows, width, c = H.shape
    total = np.empty(c)
    for i in range(rows):
        for j in range(width):
            for k in range(c):
                total[k] = 0.0
            count = 0
            for shift in range(-radius, radius + 1):
                q = j - shift
                if q < 0 or q >= width or key[i, q] != key[i, j] or key[i, j] < 0:
                    continue
                # (x + z) + y: the einsum's order in the numpy reference
                if (normal[i, q, 0] * normal[i, j, 0] + normal[i, q, 2] * normal[i, j, 2]
                        + normal[i, q, 1] * normal[i, j, 1]) <= alike:
                    continue
                d0 = points[i, q, 0] - points[i, j, 0]
                d1 = points[i, q, 1] - points[i, j, 1]
                d2 = points[i, q, 2] - points[i, j, 2]
                if d0 * d0 + d2 * d2 + d1 * d1 <= min(reach[i, q], reach[i, j]) ** 2:
                    for k in range(c):
                        total[k] += H[i, q, k]
                    count += 1
            for k in range(c):
                out[i, j, k] = total[k] / count if count > 0 else H[i, j, k]


def smooth_along(H, key, normal, points, reach, radius, axis, alike):
    """``final_gather._smooth_along`` as one loop over the pixels.

    Parameters and returns as ``final_gather._smooth_along``; ``alike`` is the
    least dot product of two normals facing alike.
    """
    # columns are the rows of the transposed image
    turn = (lambda a: a.swapaxes(0, 1)) if axis == 0 else (lambda a: a)
    H, normal, points, reach = (np.ascontiguousarray(turn(a), np.float64)
                                for a in (H, normal, points, reach))
    out = np.empty_like(H)
    _smooth_rows(H, np.ascontiguousarray(turn(key), np.int64), normal, points, reach, radius,
                 alike, out)
    return turn(out)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _point_to_polygon(x, n, poly, out):
    L, m, k = x.shape[0], x.shape[1], poly.shape[1]
    r = np.empty((k + 1, 3))
    term = np.empty(k)
    for l in range(L):
        for i in range(m):
            for q in range(k + 1):
                v = q if q < k else 0
                for j in range(3):
                    r[q, j] = poly[l, v, j] - x[l, i, j]
                # (x + z) + y: the einsum's order in the numpy reference
                length = np.sqrt(r[q, 0] * r[q, 0] + r[q, 2] * r[q, 2] + r[q, 1] * r[q, 1])
                for j in range(3):
                    r[q, j] /= length
            for q in range(k):
                a0, a1, a2 = r[q, 0], r[q, 1], r[q, 2]
                b0, b1, b2 = r[q + 1, 0], r[q + 1, 1], r[q + 1, 2]
                c0, c1, c2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
                sin = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
                cos = a0 * b0 + a1 * b1 + a2 * b2
                projected = c0 * n[l, 0] + c1 * n[l, 1] + c2 * n[l, 2]
                term[q] = projected * (np.arctan2(sin, cos) / sin if sin > 1e-300 else 0.0)
            out[l, i] = -_numpy_sum(term) / (2.0 * np.pi)


@numba.njit(cache=True, nogil=True)
def _numpy_sum(a):
    # numpy's pairwise summation of a short contiguous row: in order below 8 terms,
    # else 8 running sums combined as a tree (numpy/_core/src/umath/loops_utils.h)
    if len(a) < 8:
        total = 0.0
        for v in a:
            total += v
        return total
    s = a[:8].copy()
    whole = len(a) - len(a) % 8
    for i in range(8, whole, 8):
        for j in range(8):
            s[j] += a[i + j]
    total = ((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7]))
    for i in range(whole, len(a)):
        total += a[i]
    return total


def point_to_polygon(x, n, poly):
    """``form_factors.point_to_polygon`` as one loop over the points.

    Parameters and returns as ``form_factors.point_to_polygon``.
    """
    x, n, poly = (np.ascontiguousarray(a, np.float64) for a in (x, n, poly))
    out = np.empty(x.shape[:2])
    _point_to_polygon(x, n, poly, out)
    return out
