"""Link refinement: the error oracle, the choice of the element to split, re-linking.

Every pass tests all links at once, splits every chosen element once, and
re-links their children in one batch (one embree call per chunk of links).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .clusters import split_self_links
from .hierarchy import ranks
from .config import TOLERANCES
from .final_gather import gather_at
from .form_factors import clip_to_front, clipped_children
from .links import Links, evaluate_batches
from .sampling import cast_to


def form_factor_error(links, oracle):
    """The form-factor error dF of each link.

    Parameters
    ----------
    links : Links
    oracle : str
        "bound": the unoccluded F where visibility is partial, else F
        (Hanrahan et al. 1991: the link's whole transfer is in doubt);
        "spread": the spread of the visible point factors over the receiver's
        cells, plus the smaller of the seen and the hidden part of the
        unoccluded factor where visibility is partial (a shadow boundary may
        cross the link anywhere).

    Returns
    -------
    (L,) float64
    """
    partial = (links.V > 0) & (links.V < 1)
    if oracle == "bound":
        return np.where(partial, links.F0, links.F)
    hidden = np.minimum(links.F, links.F0 - links.F)
    return links.spread + np.where(partial, hidden, 0.0)


def link_error(h, links, T, B, importance=None, oracle="bound"):
    """e_ij = A_i I_i rho_i (dF_ij B_j + dG_ij) per link and colour channel.

    dG_ij is the error of gathering the source's mean radiosity where it is
    not even (``source_variation``).

    For a link with a cluster at an end, A_i I_i rho_i is summed over the
    receiver's faces with the weights the transport hands them its irradiance
    by, and B_j is the source's projected-area mean (``transport.ClusterTransfer``):
    the cluster's mean importance would hide a visible face among unseen ones.

    Parameters
    ----------
    h : Hierarchy
    links : Links
        The links ``T`` was built from.
    T : Transport
    B : (n, c) float64, W/m^2
        Radiosity of every element (pulled from the leaves).
    importance : (n, c) float64 or None
        Importance of every element; None is importance 1 everywhere
        (plain hierarchical radiosity, then e is a power in W).
    oracle : str
        See ``form_factor_error``.

    Returns
    -------
    (L, c) float64
    """
    received, sent = _link_ends(h, links, T, B, importance)
    return received * (form_factor_error(links, oracle)[:, None] * sent
                       + np.abs(source_variation(h, links, B)))


def source_variation(h, links, B, occluders=None, rng=None):
    """dG_ij: how far a link's transfer is from what its receiver sees of an uneven source.

    A link gathers its source's mean radiosity, as if it were even over the
    source. Where the source has been split (by other links), its children's
    radiosity says whether it is: the receiver's centroid weights the
    children by its point factors to them, and, where the link is partly
    hidden and ``occluders`` are given, by the share of
    ``TOLERANCES.variation_rays`` rays from the receiver that reach each
    child. The difference between the radiosity so weighted and the mean,
    times the link's visible factor, is the transfer in doubt. The
    form-factor oracles do not see it: the museum's sculpture gathered the
    floor with the floor's form factor right to 0.1% and 17% too little
    light, for the parts of the floor it sees are brighter than the floor's
    mean; and where a desk hides the shadowed part of a wall from a
    receiver, the part it sees is the lit part. Zero for links with a
    cluster at an end and for sources that are leaves (no children to tell).

    Parameters
    ----------
    h : Hierarchy
    links : Links
        Its ``F_children`` are filled in where the links' sources are split and
        they are still NaN.
    B : (n, c) float64, W/m^2
        Radiosity of every element (pulled from the leaves).
    occluders : Occluders or None
        None: the point factors weigh the children alone, as for every link's
        error (``link_error``); the rays are cast for the seen leaves' links
        (``seen_link_error``) alone, where the hidden part matters most.
    rng : numpy.random.Generator or None

    Returns
    -------
    (L, c) float64, W/m^2 (a form factor times a radiosity)
        Signed: positive where the receiver sees the brighter part.
    """
    out = np.zeros((len(links), B.shape[1]))
    r, s = links.receiver, links.source
    split = np.flatnonzero(~h.is_cluster[r] & ~h.is_cluster[s] & (h.first_child[s] >= 0))
    if not len(split):
        return out
    r, s = r[split], s[split]
    kids = h.first_child[s][:, None] + np.arange(4)  # faces split four ways
    # the factors of earlier passes are kept with the links (``Links.F_children``)
    F = links.kept_child_factors(h, split)
    weight = F.copy()
    partial = np.flatnonzero((links.V[split] > 0) & (links.V[split] < 1))
    if occluders is not None and len(partial):
        seen = clipped_children(h, r[partial], s[partial])[2]
        seen = seen.reshape(len(partial), 4, *seen.shape[1:])
        reached = F[partial] * _reached(h, r[partial], kids[partial], seen, occluders, rng)
        total, whole = reached.sum(axis=1), F[partial].sum(axis=1)
        # the children the rays reach take the link's factor; none reached: they tell nothing
        weight[partial] = np.where(total[:, None] > 0, reached * (whole / np.where(
            total > 0, total, 1.0))[:, None], F[partial])
    seen_mean = np.einsum("lk,lkc->lc", weight, B[kids])
    out[split] = (seen_mean - F.sum(axis=1)[:, None] * B[s]) * links.V[split, None]
    return out


def _reached(h, receiver, kids, seen, occluders, rng):
    """(l, 4) float64: the kernel-weighted share of rays from each receiver to each child.

    Parameters
    ----------
    receiver : (l,) int64
    kids : (l, 4) int64
        The children of each link's source.
    seen : (l, 4, 8, 3) float64, m
        Each child clipped to the front of its receiver.
    """
    r = np.repeat(receiver, 4)
    lit, _ = clip_to_front(h.vertices[r], h.vertices[kids.ravel(), 0], h.normal[kids.ravel()])
    seen_w, total_w = cast_to(lit[:, None], seen.reshape(-1, *seen.shape[2:]), h.normal[r],
                              h.normal[kids.ravel()], TOLERANCES.variation_rays, occluders, rng)
    return (seen_w / total_w).reshape(-1, 4)


def contact_error(h, links, T, B, contact, importance=None):
    """e_i = A_i I_i rho_i sum_j F0_ij B_j for the elements a contact line crosses.

    Why: where an object rests on a floor or cuts through it, the floor's
    radiosity jumps along the contact line (lit on one side, inside the
    object on the other), a discontinuity of B itself (D0, Heckbert 1992)
    that ``contacts`` finds from the geometry. No link sees it: a link's
    error falls by four whichever end is split, and BF refinement splits the
    larger end (Hanrahan et al. 1991), the source, until each link is small,
    while the floor element still averages its lit and its dark part (the
    4 x 4 m room of docs/design.md section 6 ended with its contact-line leaves no
    smaller than the rest of the floor). Nor do the rays single it out: with
    4 receiver cells, a boundary through a corner of an element shows as a
    few blocked rays in one cell, the same as a penumbra. The element's
    error is therefore bounded at the receiver, as Hanrahan's bound does for
    one partly visible link: all it would gather unoccluded, sum_j F0_ij B_j,
    is in doubt, on either side of the line. It falls by four per split of
    the receiver (the children the line crosses keep the bound, the others
    lose it), so refinement follows the line down to the element size at
    which it meets the threshold, and only there.

    Parameters
    ----------
    h : Hierarchy
    links : Links
        The links ``T`` was built from.
    T : Transport
    B : (n, c) float64, W/m^2
        Radiosity of every element (pulled from the leaves).
    contact : (n,) bool
        Elements a contact line crosses (``contacts.crossed``).
    importance : (n, c) float64 or None
        As in ``link_error``.

    Returns
    -------
    (n, c) float64
        Zero off the contact lines (and for clusters, which none crosses).
    """
    sent = _sent(links, T, B, T.clusters.index(links))
    on = contact[links.receiver]
    unoccluded = links.F0[on, None] * sent[on]
    gathered = np.stack([np.bincount(links.receiver[on], unoccluded[:, k], minlength=len(h))
                         for k in range(unoccluded.shape[1])], axis=1)
    return np.where(contact[:, None], h.area[:, None] * _density(T, importance) * gathered, 0.0)


def seen_error(h, links, T, B, E, frames, occluders, rng, rays):
    """e_i = A_i S_i rho_i (H_i(seen) - H_i) for the leaves a sensor's rays see.

    Why: ``<S, B>`` weights each leaf's mean radiosity by the share of the
    sensor's rays that land on it, as if its radiosity were even over it.
    Where a leaf is seen only in part, and its irradiance varies, the part
    seen is not the mean: graz's camera sees the lit floor in front of a desk,
    not the shadow under it, and ``<S, B>`` was 12% below the path tracer. No
    link's error tells: each is held to the threshold alone, while these
    errors share a sign over the leaves a camera sees and add up.
    H_i(seen) is gathered over the leaf's links (``final_gather.gather_at``,
    point factors and, where a link is partly hidden, ``rays`` rays) at the
    mean of the leaf's hit points, which the leaf's mean irradiance H_i
    stands for in ``<S, B>``; the emitted light's cluster links too, root by
    root of the lights (graz's lamps reach its walls mostly over cluster
    links: without them the criterion split 27 of its 28,673 leaves and left
    ``<S, B>`` as low). A_i S_i is the share of the rays the leaf takes, over pi.

    Parameters
    ----------
    h : Hierarchy
    links : Links
        The links ``T`` was built from.
    T : Transport
    B, E : (n_l, c) float64, W/m^2
        Leaf radiosity and emission on ``T.leaves``.
    frames : list of Hits
        Every frame of the sensors (``Hits.shares`` locates them on the current leaves).
    occluders : Occluders
    rng : numpy.random.Generator
    rays : int

    Returns
    -------
    error : (n,) float64
        The channels' mean, signed (positive: the leaf's mean gives the sensor
        too little); zero off the seen leaves.
    hits : (n,) int64
        The sensor's rays that land on each leaf, over all frames.
    share : (n,) float64
        A_i S_i: the share of the rays each leaf takes, over pi.
    """
    error, hits, share = _seen_channels(h, links, T, B, E, frames, occluders, rng, rays)
    return error.mean(axis=1), hits, share


def _seen_channels(h, links, T, B, E, frames, occluders, rng, rays, samples=None):
    """``seen_error``'s errors per channel, (n, c) float64, with its ``hits`` and ``share``.

    ``samples``: H_i(seen) is the mean over the leaf's share of that many of the
    sensor's points, drawn in proportion to their weights (``_seen_points``),
    instead of the value at their mean.
    """
    share = np.zeros(len(T.leaves))
    hits = np.zeros(len(T.leaves), np.int64)
    x = np.zeros((len(T.leaves), 3))
    parts = []
    for frame in frames:
        node, points, weight = frame.shares(h)
        weight = (np.ones(len(node)) if weight is None else weight) / (np.pi * frame.n_rays)
        row = np.searchsorted(T.leaves, node)
        hits += np.bincount(row[weight > 0], minlength=len(share))
        share += np.bincount(row, weight, minlength=len(share))
        x += np.stack([np.bincount(row, weight * points[:, k], minlength=len(share))
                       for k in range(3)], axis=1)
        parts.append((row, points, weight))
    seen = np.flatnonzero(share > 0)
    leaf = T.leaves[seen]
    error = np.zeros((len(h), B.shape[1]))
    leaf_hits, leaf_share = np.zeros(len(h), np.int64), np.zeros(len(h))
    leaf_hits[leaf], leaf_share[leaf] = hits[seen], share[seen]
    if len(seen):
        if samples is None:
            H_seen = _gathered(h, links, T, B, E, leaf, x[seen] / share[seen, None],
                               occluders, rng, rays)
        else:
            row, points = _seen_points(*(np.concatenate(a) for a in zip(*parts)), samples,
                                       rng)
            H = _gathered(h, links, T, B, E, T.leaves[row], points, occluders, rng, rays)
            drawn = np.bincount(row, minlength=len(share))[seen, None]
            H_seen = np.stack([np.bincount(row, H[:, c], minlength=len(share))[seen]
                               for c in range(H.shape[1])], axis=1) / drawn
        error[leaf] = share[seen, None] * T.rho[seen] * (H_seen - T.irradiance(B)[seen])
    return error, leaf_hits, leaf_share


def _seen_points(row, points, weight, count, rng):
    """About ``count`` of a sensor's points, drawn in proportion to their weights,
    stratified over each seen leaf's; at least one a leaf.

    A leaf takes ``count * w_i / W`` of them, rounded (at least 1), w_i its
    points' weight and W all of theirs, each in a stratum of equal weight of
    the leaf's, as ``importance_sources.object_points`` spreads its points by area.

    Parameters
    ----------
    row : (k,) int64
        Each point's leaf, as its row of ``T.leaves``.
    points : (k, 3) float64, m
    weight : (k,) float64
        Its share of the sensor; points of weight 0 are never drawn.
    count : int
    rng : numpy.random.Generator

    Returns
    -------
    row : (m,) int64
        The seen leaves' rows, sorted, each as often as it is drawn.
    points : (m, 3) float64, m
    """
    order = np.argsort(row, kind="stable")
    order = order[weight[order] > 0]
    row, points, weight = row[order], points[order], weight[order]
    cumulative = np.cumsum(weight)
    first = np.flatnonzero(np.r_[True, row[1:] != row[:-1]])
    last = np.r_[first[1:], len(row)] - 1
    start = np.r_[0.0, cumulative][first]
    total = cumulative[last] - start
    draws = np.maximum(1, np.rint(count * total / total.sum())).astype(np.int64)
    leaf = np.repeat(np.arange(len(first)), draws)
    wanted = start[leaf] + (ranks(draws) + rng.random(len(leaf))) / draws[leaf] * total[leaf]
    at = np.clip(np.searchsorted(cumulative, wanted, side="right"), first[leaf], last[leaf])
    return row[at], points[at]


def _gathered(h, links, T, B, E, leaf, x, occluders, rng, rays):
    """(k, c) float64, W/m^2: the irradiance the links bring points ``x`` on ``leaf``, the
    emitted light's cluster links root by root (``final_gather.gather_at``)."""
    return (gather_at(h, links, T, E, leaf, x, occluders, rng, rays, cluster_points=True)
            + gather_at(h, links, T, B - E, leaf, x, occluders, rng, rays))


def seen_link_error(h, links, T, B, share, occluders, rng):
    """e_ij = A_i S_i rho_i dG_ij for the links into the leaves a sensor's rays see.

    Why: a link hands its receiver the mean radiosity of its source, where
    the part of the source it sees may be brighter (``source_variation``):
    the lit part of a wall a desk half hides. office2's camera took 3.8% less
    reflected light over its seen leaves' links than rays from the same
    points into the same leaves found, 96% of it over links from split
    sources, each link under the threshold. Splitting the receiver does not
    remove it; moving the link down to the source's children does.

    Parameters
    ----------
    h : Hierarchy
    links : Links
    T : Transport
    B : (n, c) float64, W/m^2
        Radiosity of every element (pulled from the leaves).
    share : (n,) float64
        A_i S_i of every element (``seen_error``); zero off the seen leaves.
    occluders : Occluders
    rng : numpy.random.Generator

    Returns
    -------
    (L,) float64
        The channels' mean, signed as ``source_variation``; zero for links
        into leaves no ray sees.
    """
    return _seen_link_channels(h, links, T, B, share, occluders, rng).mean(axis=1)


def _seen_link_channels(h, links, T, B, share, occluders, rng):
    """``seen_link_error`` per channel: (L, c) float64."""
    out = np.zeros((len(links), B.shape[1]))
    into = np.flatnonzero(share[links.receiver] > 0)
    rho = T.pull(T.rho)
    dG = source_variation(h, links.take(into), B, occluders, rng)
    out[into] = share[links.receiver[into], None] * rho[links.receiver[into]] * dG
    return out


def seen_response(h, links, T, B, E, frames, occluders, rng, rays):
    """A sensor's response with each seen leaf's radiosity where its rays see it.

    ``<S, B> = sum_i A_i S_i B_i`` takes each leaf's mean radiosity for the
    part of it the sensor sees, and the part seen is brighter where it is the
    lit part (office2's camera: ``<S, B>`` 4.3% below the path tracer, the
    final gather 1.6%). ``<S, B>`` plus the errors the seen criterion holds
    to its share, summed with their signs: ``seen_error``'s, with the leaf's
    links gathered at its share of ``TOLERANCES.seen_points`` of the sensor's
    hit points (``_seen_points``; at their mean, as the criterion gathers, a
    wholly seen leaf under a light reads its peak), and ``seen_link_error``'s
    (the source's children weighted by what the receiver sees of them). It
    is the solution's estimate, from its links and leaf radiosity: no ray
    leaves a seen point for the light the leaves reflect, as the final
    gather's do.

    Parameters
    ----------
    h : Hierarchy
    links : Links
        The links ``T`` was built from.
    T : Transport
    B, E : (n_l, c) float64, W/m^2
        Leaf radiosity and emission on ``T.leaves``.
    frames : list of Hits
        One sensor's one frame (a camera's, a volume's): its shares are A_i S_i.
    occluders : Occluders
    rng : numpy.random.Generator
    rays : int
        As for ``seen_error``.

    Returns
    -------
    (c,) float64, W/(m^2 sr)
    """
    error, _, share = _seen_channels(h, links, T, B, E, frames, occluders, rng, rays,
                                     TOLERANCES.seen_points)
    sources = _seen_link_channels(h, links, T, T.pull(B), share, occluders, rng)
    return share[T.leaves] @ B + error.sum(axis=0) + sources.sum(axis=0)


def over_share(error, total, share):
    """(n,) bool: the largest errors, past which the rest add up to ``share * total`` at most.

    The errors are signed and the rest's sum is taken with its signs: the
    estimates at single points carry noise of either sign, which the sensor
    sums away, while the bias the criterion removes has one sign (office2:
    with their magnitudes summed, 500 leaves at a time stayed over a 1%
    share, 2.4% of noise, and the links doubled). The rest is the longest
    run of the smallest magnitudes whose sum is within the share.
    """
    order = np.argsort(np.abs(error))
    rest = np.flatnonzero(np.abs(np.cumsum(error[order])) <= share * abs(total))
    kept = rest[-1] + 1 if len(rest) else 0
    over = np.ones(len(error), bool)
    over[order[:kept]] = False
    return over


def _link_ends(h, links, T, B, importance):
    """A_i I_i rho_i at the receiving end and B_j at the sending end of each link.

    Returns
    -------
    received, sent : (L, c) float64
    """
    gathered = h.area[:, None] * _density(T, importance)
    at = T.clusters.index(links)
    received, clustered = gathered[links.receiver], at >= 0
    received[clustered] = (T.clusters.Wr.T @ gathered)[at[clustered]]
    return received, _sent(links, T, B, at)


def _density(T, importance):
    """(n, c) float64: rho_i of every element, times I_i when importance is given."""
    rho = T.pull(T.rho)
    return rho if importance is None else rho * importance


def _sent(links, T, B, at):
    """(L, c) float64: B_j of each link's source; for a cluster link (``at`` its column
    in ``T.clusters``, else -1) the projected-area mean of the source's faces."""
    sent, clustered = B[links.source], at >= 0
    sent[clustered] = (T.clusters.Ws @ B)[at[clustered]]
    return sent


@dataclass
class RefinePass:
    """What one pass did: counts for the progress bar and the stats."""

    refined: int
    split: int
    at_min_area: int
    budget_reached: bool
    evaluated: int


def choose_split(h, links, min_area):
    """Which end of each link to split: the larger, unless it is at the minimum area.

    Between faces the larger in area; with a cluster at an end, the larger in
    radius (a cluster's area is that of all its faces). Clusters can always
    be split.

    Returns
    -------
    split_receiver : (L,) bool
    possible : (L,) bool
        False where neither end may be split.
    """
    can = _splittable(h, min_area)
    r, s = links.receiver, links.source
    r_ok, s_ok = can[r], can[s]
    larger_r = np.where(h.is_cluster[r] | h.is_cluster[s], h.radius[r] >= h.radius[s],
                        h.area[r] >= h.area[s])
    split_receiver = np.where(r_ok & s_ok, larger_r, r_ok)
    return split_receiver, r_ok | s_ok


def _splittable(h, min_area):
    """(n,) bool: elements that may be split (clusters always; faces down to ``min_area``)."""
    return h.is_cluster | (h.area / 4.0 >= min_area)


def refine(h, links, error, threshold, occluders, rng, config, min_area, max_links,
           element_error=None, any_area=None, to_source=None):
    """Replace every link whose error exceeds ``threshold`` by links to the children.

    An element whose own error (``contact_error``) exceeds the threshold is
    split as a receiver, taking all its links to its children, once none of
    its links asks for a split of its own.

    Receivers are kept at the leaves: when a face is split, as a receiver or as
    a source, every link it receives moves to its four children, not only the
    one that asked. Each leaf
    then gathers its whole hemisphere at its own quadrature points, so the
    form factors of a leaf sum to exactly the covered solid angle (1 in a
    closed scene). Links held at an ancestor would be integrated over the
    ancestor's points instead; their row sums miss 1 by the variation of the
    point factor across the ancestor, an error a reflectance of 0.99
    amplifies a hundredfold (docs/design.md section 6, the furnace).

    A cluster's link with itself is replaced by the links between its
    children (``clusters.split_self_links``); it does not move with the
    cluster's other links.

    Parameters
    ----------
    h : Hierarchy
        Grown in place by the splits.
    links : Links
    error : (L,) float64
    threshold : float
    occluders : Occluders
    rng : numpy.random.Generator
    config : SolverConfig
    min_area : float, m^2
    max_links : int
        When refining every candidate would exceed it, the largest errors
        are refined first and the pass reports ``budget_reached``.
    element_error : (n,) float64 or None
        Each element's ``contact_error``; None for none.
    any_area : (n,) bool or None
        Elements the element error splits below ``min_area`` too (the seen
        leaves that ``seen_error`` holds to its share and that still take
        enough of the sensor's rays to say where in them the light is seen).
    to_source : (L,) bool or None
        Links refined at their source whichever end is larger (those
        ``seen_link_error`` holds to its share: their error is in the source).

    Returns
    -------
    links : Links
    report : RefinePass
    """
    split_receiver, possible = choose_split(h, links, min_area)
    if to_source is not None:
        # their sources are split already: the link moves down to the children
        split_receiver, possible = split_receiver & ~to_source, possible | to_source
    if element_error is not None:
        # An element over the threshold is split through its links (all move with
        # it), ranked by the larger of the two errors. It waits while a link of its
        # own asks for a split: splitting the receiver first would divide that
        # link's error by four and leave its source coarser than BF refinement
        # alone leaves it, so that the element error would coarsen the solution
        # elsewhere instead of only adding leaves along the line (a receiver-wide
        # error that preempted them, tried with a ray-based shadow bound, left the
        # Cornell box's floor and ceiling means 2.5% and 2.7% off the reference).
        busy = np.zeros(len(h), bool)
        busy[links.receiver[(error > threshold) & possible]] = True
        can = _splittable(h, min_area)
        if any_area is not None:
            can = can | any_area
        receiver_over = ((element_error[links.receiver] > threshold) & ~busy[links.receiver]
                         & can[links.receiver])
        error = np.where(receiver_over, np.maximum(error, element_error[links.receiver]), error)
        split_receiver = split_receiver | receiver_over
        possible = possible | receiver_over
    own = links.receiver == links.source
    over = error > threshold
    chosen = np.flatnonzero(over & possible)
    order = chosen[np.argsort(error[chosen])[::-1]]
    # each split face takes all the links it receives down: count them before choosing
    moved = np.where(h.is_cluster, 0, np.bincount(links.receiver, minlength=len(h)))
    split_end = np.where(split_receiver[order], links.receiver[order], links.source[order])
    first = np.zeros(len(order), bool)
    first[np.unique(split_end, return_index=True)[1]] = True
    # a face splits into four; a cluster into the children it has
    extra = np.where(h.is_cluster, h.n_children, 4) - 1
    cost = np.where(own[order], (extra[split_end] + 1) ** 2 - 1,
                    extra[split_end] * (moved[split_end] * first + ~split_receiver[order]))
    room = max(0, max_links - len(links))
    budget_reached = cost.sum() > room
    if budget_reached:
        order = order[np.cumsum(cost) <= room]
    by_self = np.zeros(len(links), bool)
    by_self[order[own[order]]] = True
    order = order[~own[order]]
    # a face split as a source takes the links it receives down too: left at the parent,
    # they would hand its children its mean (the museum's pedestal top under the sculpture:
    # 0.04 m^2 leaves at 10.3 W/m^2 where the path tracer finds 7.2-12.3)
    split_source = links.source[order[~split_receiver[order]]]
    receivers = np.unique(np.concatenate([links.receiver[order[split_receiver[order]]],
                                          split_source[~h.is_cluster[split_source]]]))
    by_receiver = np.isin(links.receiver, receivers) & ~own
    by_source = np.zeros(len(links), bool)
    by_source[order[~split_receiver[order]]] = True
    by_source &= ~by_receiver
    n_before = len(h)
    h.split(np.concatenate([receivers, links.source[by_source]]))
    receiver, source = np.concatenate(
        [_to_children(h, links.receiver[by_receiver], links.source[by_receiver]),
         _to_children(h, links.source[by_source], links.receiver[by_source])[::-1],
         split_self_links(h, links.receiver[by_self])], axis=1)
    new = evaluate_batches(h, receiver, source, occluders, rng, config)
    replaced = by_receiver | by_source | by_self
    report = RefinePass(int(replaced.sum()), (len(h) - n_before) // 4,
                        int((over & ~possible).sum()), bool(budget_reached), len(receiver))
    return Links.concat([links.take(~replaced), new]), report


def _to_children(h, split, other):
    """(2, k) int64: each split element's children paired with the other end."""
    kids, owner = h.children(split)
    return np.stack([kids, other[owner]])
