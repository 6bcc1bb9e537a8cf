"""A camera path's sensor by final gather at a stratified sample of its frames' cells.

A path shows the mean over its frames of each frame's mean radiance. Read
from the leaves (``<S, B>``, ``frames_mean``) it weights each leaf's mean
radiosity by the share of the rays that land on it, and where a leaf is seen
in part the part seen is not the mean (``docs/design.md`` section 13, items 5
and 6). Gathering every cell of every frame, as a view is gathered, costs a
camera's gather per frame (the gallery's 12 frames, 172,800 pixels, took
106 s); the frames' mean needs far fewer points. What a frame's leaves show
is known at every cell at no cost (``Hits.radiance``), so only the gather's
difference from it is sampled (a control variate: the gallery's lights in
view, 36 times its walk's mean radiance, vary between cells, their
difference does not; 1.0% standard error at 2,048 cells a frame without it,
0.027% with it). Each
frame's cell grid is cut into blocks of about equal size and one cell drawn
uniformly in each (stratified sampling), gathered at its hit point like an
object's or a volume's points (``sensors.gathered_at``, without the image's
smoothing, so that the estimate is unbiased). Two blocks side by side form a
pair, and the squared difference of their values estimates the pair's
variance (the collapsed-strata estimate): the standard error reported.
"""
from __future__ import annotations

import numpy as np

from .solution import rgb


def block_cells(shape, blocks, rng):
    """One cell drawn uniformly in each block of a frame's cell grid.

    The grid's rows are cut into ``blocks[0]`` bands and its columns into
    ``blocks[1]`` (an even count, so that blocks pair side by side), at
    ``floor(k n / m)``: the blocks' sizes differ by at most a row or a column.

    Parameters
    ----------
    shape : (2,) int
        The grid's cells, rows and columns (a camera's height and width times
        its cells per pixel side).
    blocks : (2,) int
        Bands of rows and of columns; at most ``shape``, the columns even.
    rng : numpy.random.Generator

    Returns
    -------
    cell : (b,) int64
        Row-major cell index of each block's cell, ``b = blocks[0] * blocks[1]``,
        blocks in row-major order (a pair is two consecutive blocks).
    weight : (b,) float64
        Each block's share of the grid's cells (they sum to 1).
    """
    edges = [np.arange(m + 1) * n // m for n, m in zip(shape, blocks)]
    low = [e[:-1] for e in edges]
    size = [np.diff(e) for e in edges]
    row = low[0][:, None] + (rng.random((blocks[0], blocks[1])) * size[0][:, None]).astype(np.int64)
    col = low[1][None, :] + (rng.random((blocks[0], blocks[1])) * size[1][None, :]).astype(np.int64)
    weight = np.outer(size[0], size[1]) / (shape[0] * shape[1])
    return (row * shape[1] + col).ravel(), weight.ravel()


def frame_blocks(shape, count):
    """Bands of rows and (an even count of) columns giving about ``count`` blocks of
    about square cells: (2,) int, each at least 1 (columns 2) and at most ``shape``."""
    side = np.sqrt(shape[0] * shape[1] / max(count, 2))
    rows = int(np.clip(round(shape[0] / side), 1, shape[0]))
    cols = int(np.clip(2 * round(shape[1] / side / 2), 2, shape[1] - shape[1] % 2))
    return rows, cols


def stratified_mean(value, weight, base):
    """The mean of a frame from one value per block, and its variance.

    Parameters
    ----------
    value : (b, c) float64
        Each block's drawn value, blocks paired as consecutive rows: the
        gathered radiance less the leaf's (W/(m^2 sr)).
    weight : (b,) float64
        Each block's share of the frame (summing to 1).
    base : (c,) float64, W/(m^2 sr)
        The frame's mean leaf radiance over all its cells.

    Returns
    -------
    mean : (c,) float64
        ``base + sum_k weight_k value_k``.
    variance : (c,) float64
        Of ``mean``: over the pairs, the squared difference of their two values
        times their mean weight squared (a pair's strata taken as one, which
        overestimates the variance where the frame varies between them).
    """
    pairs = value.reshape(-1, 2, value.shape[1])
    w = weight.reshape(-1, 2).mean(axis=1)
    variance = ((pairs[:, 0] - pairs[:, 1]) ** 2 * (w ** 2)[:, None]).sum(axis=0)
    return base + weight @ value, variance


def gathered_path(state, T, B, path, frames, gathered_at):
    """A camera path's sensor by final gather at ``config.path_points`` cells a frame.

    Parameters
    ----------
    state : SolverState
    T : Transport
    B : (n_l, c) float64, W/m^2
        On ``T.leaves``.
    path : CameraPath
    frames : list of Hits
        Its frames' cells, ``config.subpixels`` a pixel side, in
        ``cameras.camera_rays`` order (``importance_sources.sensor_hits``).
    gathered_at : callable
        ``sensors.gathered_at``: (state, T, B, leaf, x, rng) -> (k, c) radiance
        of points on leaves, W/(m^2 sr).

    Returns
    -------
    dict
        ``gathered`` (3,) list, W/(m^2 sr): the mean over the frames of each
        frame's estimated mean gathered radiance, its leaves' mean radiance
        over all its cells plus the mean of the gather's difference from it
        at the drawn cells (a cell that sees nothing is black);
        ``gathered_stderr`` (3,) list, W/(m^2 sr): its standard error;
        ``gathered_points``: the cells gathered.
    """
    s, rng = state.config.subpixels, state.sensors.gather_rng
    shape = (path.resolution[1] * s, path.resolution[0] * s)
    blocks = frame_blocks(shape, state.config.path_points)
    drawn = [block_cells(shape, blocks, rng) for _ in frames]
    # every cell's leaf value (B / pi, misses black), the control variate of its gather
    leaf_value = [hits.radiance(state.h, T.leaves, B) for hits in frames]
    at = [_seen_index(hits, cell) for hits, (cell, _) in zip(frames, drawn)]
    seen = [a >= 0 for a in at]
    points = [hits.points[a[m]] for hits, a, m in zip(frames, at, seen)]
    leaf = np.concatenate([hits.node[a[m]] for hits, a, m in zip(frames, at, seen)])
    with state.timer("gather"):
        radiance = gathered_at(state, T, B, leaf, np.concatenate(points), rng)
    gathered = np.zeros((len(frames) * len(drawn[0][0]), B.shape[1]))
    gathered[np.concatenate(seen)] = radiance
    means, variances = zip(*(
        stratified_mean(g - v[cell], w, v.mean(axis=0))
        for g, v, (cell, w) in zip(gathered.reshape(len(frames), -1, B.shape[1]), leaf_value,
                                   drawn)))
    return {"gathered": rgb(np.mean(means, axis=0)).tolist(),
            "gathered_stderr": rgb(np.sqrt(np.sum(variances, axis=0)) / len(frames)).tolist(),
            "gathered_points": int(len(leaf))}


def _seen_index(hits, cell):
    """(k,) int64: the row of ``hits.points`` of each of ``cell``'s rays, -1 where it
    saw no front (``hits.ray`` is sorted)."""
    if not len(hits.ray):
        return np.full(len(cell), -1, np.int64)
    row = np.minimum(np.searchsorted(hits.ray, cell), len(hits.ray) - 1)
    return np.where(hits.ray[row] == cell, row, -1)
