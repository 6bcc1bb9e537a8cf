"""Light transport on the hierarchy: gather over links, push-pull, and the adjoint.

Unknowns live on the leaves. With P the leaf ancestry (push), R the
area-weighted mean of leaves over each element (pull, R = A^-1 P^T A_leaf) and
K the link matrix (K[i, j] = F_ij), one bounce is

    B <- E + rho * P K R B            (gather at every level, push to the leaves)

and importance, its adjoint under the area-weighted inner product
(docs/design.md section 1), flows the other way on the same links:

    I <- S + P A^-1 K^T P^T (A rho I).

A link with a cluster at one end does not push or pull uniformly: it is
``Wr F Ws`` in K, where Ws takes the radiosity of the source's faces
weighted by their projected area towards the receiver, and Wr hands the
irradiance to the receiver's faces in proportion to their cosine towards
the source (Smits, Arvo and Greenberg 1994), times whether each face sees the
source (``visibility.visible_weights``): a face of a cluster turned away from a light,
or hidden from it, receives nothing from it.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .clusters import orientation_weights
from .config import TOLERANCES
from .errors import NonFiniteError
from .hierarchy import find
from .visibility import root_cells, visible_weights


@dataclass
class Transport:
    """The operators of one link configuration.

    Attributes
    ----------
    leaves : (n_l,) int64
    P : (n_l, n) csr_matrix
        Push (ancestry of the leaves).
    K : (n, n) csr_matrix
        Form factors of the links between faces, ``K[receiver, source]``.
    clusters : ClusterTransfer
        The links with a cluster at one end.
    area : (n,) float64, m^2
        Areas of all elements.
    rho : (n_l, c) float64
        Leaf reflectance per channel.
    tau, sigma : (n_l,) float64
        Scaling of each leaf's row and column (``normalise``).
    emits : (n_l,) float64
        1 on the leaves that emit, whose links ``normalise`` leaves unscaled.
    tau_e : (n_l,) float64
        Scaling of each leaf's row of links from emitting leaves (at most 1).
    covered : (n_l,) float64 or None
        The share of each leaf's hemisphere surfaces fill, its row's target
        (``normalise``); None where it was not given.
    """

    leaves: np.ndarray
    P: sp.csr_matrix
    K: sp.csr_matrix
    area: np.ndarray
    rho: np.ndarray
    clusters: "ClusterTransfer"
    tau: np.ndarray | None = None
    sigma: np.ndarray | None = None
    emits: np.ndarray | None = None
    tau_e: np.ndarray | None = None
    covered: np.ndarray | None = None

    @classmethod
    def build(cls, h, links, rho_surface, covered=None, normalise=True, previous=None,
              occluders=None, rng=None, E_surface=None):
        """Operators for hierarchy ``h`` and its links.

        Parameters
        ----------
        h : Hierarchy
        links : Links
        rho_surface : (s, c) float64
            Reflectance of each scene surface.
        covered : (n_l,) float64, optional
            The share of each leaf's hemisphere that fronts of surfaces fill
            (``visibility.covered``); see ``normalise``.
        normalise : bool
            Scale rows and columns (``normalise``); False leaves the operator
            as the links give it.
        previous : ClusterTransfer, optional
            The last pass's ``clusters``, whose weights are reused.
        occluders : Occluders, optional
            With ``rng``: cluster weights see which faces the other end
            can reach (``ClusterTransfer.build``); else by orientation alone.
        rng : numpy.random.Generator, optional
        E_surface : (s, c) float64, optional
            Emission of each scene surface: the links from emitting leaves
            are not scaled (``normalise``).
        """
        leaves, P = h.push_matrix()
        clustered = links.clustered(h)
        K = face_matrix(h, links, np.flatnonzero(~clustered))
        T = cls(leaves, P, K, h.area, rho_surface[h.surface[leaves]],
                ClusterTransfer.build(h, links.take(clustered), previous, occluders, rng))
        T.emits = np.zeros(len(leaves)) if E_surface is None else \
            (E_surface[h.surface[leaves]] > 0).any(axis=1).astype(float)
        T.covered = covered
        T.tau, T.sigma, T.tau_e = (T.normalise(covered) if normalise else
                                   (np.ones(len(leaves)), 1.0 - T.emits, np.ones(len(leaves))))
        return T

    def coverage(self):
        """(n_l,) float64: how much of each leaf's hemisphere its links cover (row sums).

        1 in a closed scene; what is missing leaves the scene (an opening, or
        the buried part of a leaf under an object resting on it).
        """
        return self._gather(np.ones(len(self.leaves)))

    @property
    def leaf_area(self):
        """(n_l,) float64, m^2."""
        return self.area[self.leaves]

    def _gather(self, x):
        """Unscaled ``P K R x`` for leaf values x, (n_l, ...) -> (n_l, ...)."""
        pulled = self.pull(x)
        return self.P @ (self.K @ pulled + self._clustered(pulled))

    def pull(self, x):
        """``R x``: the area-weighted mean of leaf values over each element.

        (n_l, ...) -> (n, ...)
        """
        shape = (-1, *[1] * (x.ndim - 1))
        return (self.P.T @ (self.leaf_area.reshape(shape) * x)) / self.area.reshape(shape)

    def _clustered(self, pulled):
        """What the links with a cluster at one end gather from element values, (n, ...)."""
        c = self.clusters
        return c.Wr @ (c.F.reshape((-1, *[1] * (pulled.ndim - 1))) * (c.Ws @ pulled))

    def terms(self):
        """The operator's terms ``(row, column, gather, scatter)``: ``H = sum of row *
        gather(column * B)``, (n_l,) float64 scales and the unscaled ``P K R`` and
        its adjoint. The links from emitting leaves form their own term, unscaled
        but for a cap on each row (``normalise``), gathered from the few elements
        above the emitting leaves only (``_emitted``)."""
        scaled = (self.tau, self.sigma, self._gather, self._scatter)
        if not self.emits.any():
            return (scaled,)
        return scaled, (self.tau_e, self.emits, self._gather_emitted, self._scatter_emitted)

    @cached_property
    def _emitted(self):
        """``P K R`` restricted to the sources above an emitting leaf.

        Returns
        -------
        above : (k,) int64
            The elements with an emitting leaf below them (or one themselves).
        P, K, Wr, F, Ws : sparse matrices and (u,) float64
            ``self.P`` and ``self.K`` cut to those columns; the cluster links
            whose source weights reach them.
        """
        above = np.flatnonzero(self.P.T @ self.emits > 0)
        c = self.clusters
        Ws = c.Ws[:, above]
        used = np.flatnonzero(np.diff(Ws.indptr))
        return (above, self.P[:, above].tocsc(), self.K[:, above].tocsr(),
                c.Wr[:, used].tocsr(), c.F[used], Ws[used])

    def _gather_emitted(self, x):
        """``_gather`` of leaf values zero but on the emitting leaves, (n_l, ...)."""
        above, P, K, Wr, F, Ws = self._emitted
        shape = (-1, *[1] * (x.ndim - 1))
        pulled = (P.T @ (self.leaf_area.reshape(shape) * x)) / self.area[above].reshape(shape)
        return self.P @ (K @ pulled + Wr @ (F.reshape(shape) * (Ws @ pulled)))

    def _scatter_emitted(self, y):
        """``_scatter`` on the emitting leaves (zero elsewhere), (n_l, ...)."""
        above, P, K, Wr, F, Ws = self._emitted
        shape = (-1, *[1] * (y.ndim - 1))
        W = self.P.T @ (self.leaf_area.reshape(shape) * y)
        sent = K.T @ W + Ws.T @ (F.reshape(shape) * (Wr.T @ W))
        return self.emits.reshape(shape) * (P @ (sent / self.area[above].reshape(shape)))

    def parts(self, B):
        """The parts of ``irradiance``, for gathering the links between faces elsewhere.

        Parameters
        ----------
        B : (n_l, c) float64, W/m^2

        Returns
        -------
        pulled : list of ((n_l,) float64, (n, c) float64 W/m^2)
            Per term, its row scale and ``R (column * B)``: the radiosity each
            element sends over its links.
        clustered : (n_l, c) float64, W/m^2
            What the links with a cluster at one end hand each leaf, scaled;
            ``irradiance(B) = sum of row * P K pulled + clustered``.
        """
        pulled = [(row, self.pull(column[:, None] * B)) for row, column, _, _ in self.terms()]
        return pulled, sum(row[:, None] * (self.P @ self._clustered(x)) for row, x in pulled)

    def _scatter(self, y):
        """Unscaled ``A^-1 (P K R)^T A y``: where the power sent from each leaf lands."""
        shape = (-1, *[1] * (y.ndim - 1))
        W = self.P.T @ (self.leaf_area.reshape(shape) * y)
        c = self.clusters
        clustered = c.Ws.T @ (c.F.reshape(shape) * (c.Wr.T @ W))
        return self.P @ ((self.K.T @ W + clustered) / self.area.reshape(shape))

    def normalise(self, covered=None):
        """Row and column scalings that make each leaf's form factors sum to what it sees.

        The form factors of a leaf sum to the share of its hemisphere that
        surfaces fill (the row sum property, Cohen and Wallace 1993: 1 for a
        closed hemisphere), estimated by ``covered``'s rays, and by reciprocity
        the same share of the power it sends lands somewhere (its column). Its
        links miss that by their errors: the quadrature near a close source,
        Monte Carlo cluster factors, the share of a cluster link a face is
        handed, a link held at an ancestor split evenly over the leaves.
        Scaling rows keeps the relative weights of a leaf's links and corrects
        their total, which a reflectance near 1 amplifies; a few alternating
        column sweeps then restore the power balance. A hemisphere that is
        all but closed (``TOLERANCES.closed_share``) is scaled as a closed
        one; any other row keeps its links, capped at 1. Only scaling the
        leaves whose every ray met a surface, and capping the others, left the
        classroom's leaves that see a crack by the door or the floor's edge or
        the black back of a one-sided face (38% of its area) 2.8% short of
        their rays' share (``docs/design.md`` section 13 item 14). Every scaling is
        bounded by ``TOLERANCES.max_scale``.

        The links from emitting leaves are left out of the scaling: refinement
        resolves them first (they carry the most power), and a row short of
        other links would scale them too, each receiver by its own deficit,
        the sweeps then dimming the light to restore its column on average
        (graz: a lamp's column scaled by 0.84 dimmed the view's direct light by
        6%). A row is made up from its other links, its emitted part only
        capped at the row's target, unless it has no other links (a furnace,
        where every leaf emits). A leaf that does not reflect takes its
        target from its column, the rows of the leaves it sends to (its own
        row is never refined), capped at 1, or 1 if its hemisphere is closed.

        Parameters
        ----------
        covered : (n_l,) float64, optional
            The share of each leaf's hemisphere that surfaces fill
            (``visibility.covered``). None: cap every row at 1.

        Returns
        -------
        tau, sigma, tau_e : (n_l,) float64
            ``H = tau * P K R (sigma * B) + tau_e * P K R (emits * B)``;
            ``sigma`` is 0 on the emitting leaves.
        """
        emitted = self._gather_emitted(self.emits)
        other = self._gather(1.0 - self.emits)
        reflects = (self.rho > 0).any(axis=1)
        share = np.minimum(np.where(reflects, emitted + other,
                                    self._scatter(np.ones_like(other))), 1.0)
        covered = np.zeros(len(other)) if covered is None else np.asarray(covered)
        target = np.where(reflects & (covered >= TOLERANCES.closed_share), covered,
                          np.where(covered >= 1.0, 1.0, share))
        tau_e = _ratio(np.where(other > 0, np.minimum(target, emitted), target), emitted, 0.0, 1.0)
        rest = target - tau_e * emitted
        tau = _ratio(rest, other, 0.0)
        for _ in range(TOLERANCES.normalise_sweeps):
            sigma = (_ratio(target, self._scatter(tau), 1.0 / TOLERANCES.max_scale, 1.0)
                     * (1.0 - self.emits))
            tau = _ratio(rest, self._gather(sigma), 0.0)
        return tau, sigma, tau_e

    def row_sums(self):
        """(n_l,) float64: each leaf's form factors summed in the normalised operator."""
        return sum(row * gather(column) for row, column, gather, _ in self.terms())

    def sent(self):
        """(n_l,) float64: the share of the power leaving each leaf that the operator
        lands on a leaf (column sums, by reciprocity; the rest escapes)."""
        return sum(column * scatter(row) for row, column, _, scatter in self.terms())

    def irradiance(self, B):
        """Irradiance H on the leaves from leaf radiosity B, both (n_l, c), W/m^2."""
        return sum(row[:, None] * gather(column[:, None] * B)
                   for row, column, gather, _ in self.terms())

    def bounce(self, B):
        """``rho * H(B)``: one gather and push-pull of radiosity."""
        return self.rho * self.irradiance(B)

    def bounce_adjoint(self, I):
        """The adjoint of ``bounce`` under <x, y> = sum A x y: scatter importance."""
        return sum(column[:, None] * scatter(row[:, None] * self.rho * I)
                   for row, column, _, scatter in self.terms())


@dataclass(frozen=True)
class ClusterTransfer:
    """The links with a cluster at one end, in the transport's own order.

    Attributes
    ----------
    key : (Lc,) int64
        ``receiver << 32 | source`` of each link, to find it again next pass.
    Wr : (n, Lc) csc_matrix
        ``Wr[q, l] = w_q`` on the receiver of link l.
    F : (Lc,) float64
    Ws : (Lc, n) csr_matrix
        ``Ws[l, q] = A_q w_q / A`` on the source of link l (the weights of the
        projected-area mean of the source's radiosity).
    cells : (r, 4**TOLERANCES.weight_level, 3) float32 or None, m
        The roots' ray starts of ``visibility.visible_weights`` (the roots never change
        during a solve: made once, handed on with ``previous``).
    """

    key: np.ndarray
    Wr: sp.csc_matrix
    F: np.ndarray
    Ws: sp.csr_matrix
    cells: np.ndarray | None = None

    @classmethod
    def build(cls, h, links, previous=None, occluders=None, rng=None):
        """The oriented push and pull of links with a cluster at one end.

        For a cluster end, each root q in it gets the weight
        w_q = c_q A / sum(A_q c_q) of ``clusters.orientation_weights`` (c_q
        the point factor of the root towards the other end, A the cluster's
        area): the area-weighted mean of w over the cluster is 1, so the
        link's F keeps its meaning (the mean over the cluster). A face end
        has the single weight 1 on itself.

        Parameters
        ----------
        h : Hierarchy
        links : Links
            Only links with a cluster at one end.
        previous : ClusterTransfer, optional
            Of the last pass: the weights of the links it shares are taken
            from it rather than computed again (they depend on the geometry and
            on one draw of visibility rays, not on B).
        occluders : Occluders, optional
            With ``rng``, each weight is also multiplied by the share of rays
            from the root that reach the other end (``visibility.visible_weights``).
        rng : numpy.random.Generator, optional
        """
        n = len(h)
        key = (links.receiver << 32) | links.source
        at = find(previous.key, key) if previous is not None else np.full(len(key), -1)
        known = at >= 0
        old = at[known]
        fresh = links.take(~known)
        q_r, l_r, w_r = orientation_weights(h, fresh.receiver, h.centroid[fresh.source],
                                             h.radius[fresh.source])
        q_s, l_s, w_s = orientation_weights(h, fresh.source, h.centroid[fresh.receiver],
                                             h.radius[fresh.receiver])
        cells = None if previous is None else previous.cells
        if occluders is not None and rng is not None:
            cells = root_cells(h, occluders.offset) if cells is None else cells
            ends_r, ends_s = (q_r, l_r, w_r), (q_s, l_s, w_s)
            w_r = visible_weights(h, ends_r, fresh.receiver, fresh.source, ends_s, occluders,
                                  rng, cells)
            w_s = visible_weights(h, ends_s, fresh.source, fresh.receiver, ends_r, occluders,
                                  rng, cells)
        # most roots of a large cluster face away from the other end or are hidden
        # from it (graz: 83% of the weights): no entries for them
        r, s = w_r > 0, w_s > 0
        Wr = sp.csc_matrix((w_r[r], (q_r[r], l_r[r])), shape=(n, len(fresh)))
        Ws = sp.csr_matrix((h.area[q_s[s]] * w_s[s] / h.area[fresh.source][l_s[s]],
                            (l_s[s], q_s[s])), shape=(len(fresh), n))
        if known.any():
            kept_r, kept_s = previous.Wr[:, old], previous.Ws[old]
            Wr = sp.hstack([sp.csc_matrix((kept_r.data, kept_r.indices, kept_r.indptr),
                                          shape=(n, len(old))), Wr], format="csc")
            Ws = sp.vstack([sp.csr_matrix((kept_s.data, kept_s.indices, kept_s.indptr),
                                          shape=(len(old), n)), Ws], format="csr")
        return cls(np.concatenate([key[known], key[~known]]), Wr,
                   np.concatenate([links.F[known], links.F[~known]]), Ws, cells)

    def index(self, links):
        """(L,) int64: each link's column here, -1 for the links between faces."""
        return find(self.key, (links.receiver << 32) | links.source)


def face_matrix(h, links, rows):
    """(n, n) csr_matrix: the links between faces ``rows``, ``K[receiver, source] = F``.

    A link whose source has been split (for its other links) and which sees
    all of it gathers the children rather than their mean: the children's
    shares of its F are the receiver centroid's point factors to them
    (``Links.kept_child_factors``), so that a receiver near the bright part
    of a source takes more of that part. The mean hands every receiver the
    source's even radiosity: office2's whole-visibility links from split
    sources handed the view's leaves 1.3-1.7% of ``<S, B>`` too little (booked
    by rays), their ``refinement.source_variation`` summing to 1.8%, every
    link under the threshold and all of one sign (docs/design.md section 13
    item 11). Partly hidden links keep the mean: which children they see,
    the point factors do not say.

    Parameters
    ----------
    h : Hierarchy
    links : Links
        Their ``F_children`` are filled where asked for.
    rows : (k,) int64
        The links between faces to take.

    Returns
    -------
    scipy.sparse.csr_matrix
    """
    whole = rows[(h.first_child[links.source[rows]] >= 0) & (links.V[rows] >= 1.0)]
    F = links.kept_child_factors(h, whole)
    total = F.sum(axis=1)
    spread = total > 0
    whole, F, total = whole[spread], F[spread], total[spread]
    mean = np.setdiff1d(rows, whole, assume_unique=True)
    kids = h.first_child[links.source[whole]][:, None] + np.arange(4)
    share = links.F[whole, None] * F / total[:, None]
    receiver = np.concatenate([links.receiver[mean], np.repeat(links.receiver[whole], 4)])
    source = np.concatenate([links.source[mean], kids.ravel()])
    return sp.csr_matrix((np.concatenate([links.F[mean], share.ravel()]), (receiver, source)),
                         shape=(len(h), len(h)))


def _ratio(target, value, low, empty=0.0):
    """target / value clipped to [low, TOLERANCES.max_scale]; ``empty`` where value is 0."""
    ok = value > 0
    return np.where(ok, np.clip(target / np.where(ok, value, 1.0), low, TOLERANCES.max_scale),
                    empty)


def solve_fixed_point(bounce, b, x0, rtol, max_iterations):
    """Solve ``x = b + bounce(x)`` by GMRES, one gather and push-pull per iteration.

    Parameters
    ----------
    bounce : callable
        (n, c) float64 -> (n, c) float64, linear.
    b : (n, c) float64
        The source term (emission, or direct importance).
    x0 : (n, c) float64 or None
        Warm start (the previous refinement pass's solution).
    rtol : float
        Relative residual ``|x - b - bounce(x)| / |b|`` to reach.
    max_iterations : int
        Cap on the bounces applied.

    Returns
    -------
    x : (n, c) float64
    iterations : int
    residual : float
        The relative residual reached, recomputed from ``x``.

    Raises
    ------
    NonFiniteError
        The residual is NaN or infinite: ``x`` is no solution.
    """
    shape, norm_b = b.shape, np.linalg.norm(b)
    if norm_b == 0:
        return np.zeros(shape), 0, 0.0
    count = [0]

    def matvec(v):
        count[0] += 1
        x = v.reshape(shape)
        return (x - bounce(x)).ravel()

    A = spla.LinearOperator((b.size, b.size), matvec=matvec, dtype=np.float64)
    guess = None if x0 is None else x0.ravel()
    # each GMRES cycle spends one bounce on its starting residual and `restart` more
    restart = max(1, min(TOLERANCES.gmres_restart, max_iterations - 1))
    x, _ = spla.gmres(A, b.ravel(), x0=guess, rtol=rtol, atol=0.0, restart=restart,
                      maxiter=max(1, max_iterations // (restart + 1)))
    x = x.reshape(shape)
    residual = np.linalg.norm(x - b - bounce(x)) / norm_b
    if not np.isfinite(residual):
        raise NonFiniteError(f"the linear solve diverged (residual {residual}): emission or "
                             "reflectance out of the range in which it stays finite")
    return x, count[0], float(residual)
