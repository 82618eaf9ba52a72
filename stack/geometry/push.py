"""The push of a hand along its approach until it touches a cloud: one lattice push for every caller.

QD's hypotheses (:mod:`stack.detection.hypotheses`; the paper: "the closing region of the hand
is centered on the sampled point and the hand is pushed forward until some part of it contacts
the point cloud"), the training data (:mod:`stack.data.generate`, :mod:`stack.learning.trainer`), the
selection hierarchy's push forward (:func:`stack.selection.hierarchy.push_forward`) and the
realistic label batches of :func:`stack.groundtruth.labels.pushed_grasps_from_view` all push
with :func:`push_offsets`; GPD's deepening of each hand (:mod:`stack.detection.gpd`) runs the
same rule inside its own search kernel, made of the rule's point-by-point building blocks
(below), on the points it already gathered per sample.

Frames: the cloud, the centres and the rotations R_CG are in one frame (C for the detectors,
F for the selection); grasp frame G as in :mod:`stack.geometry.hand` (+z_G approach, +y_G
closing axis, origin at the centre of the closing region).

The rule (:func:`push_to_contact`)
  For a sampled point c and an orientation R_CG, the hand starts centred: G's origin at c.
  It moves only along its approach, to offsets s on the lattice ``s = k * step`` (G's origin
  at ``c + s z_G``), and the collision test is :mod:`stack.geometry.hand_collision`'s (fingers fully
  open, closed boxes: fingers and palm; the closing region does not collide).

  - Centred pose free: push forward, k = 1, 2, ..., to the last free offset before the first
    colliding one (the hand stops less than one ``step`` short of touching). No contact
    within ``max_forward``: invalid.
  - Centred pose in collision: back off, k = -1, -2, ..., to the first free offset (the hand
    then touches the cloud at the next step forward, so pushing from there ends at once). No
    free offset within ``max_back``: invalid.
  - After either, the pose is invalid if its closing region holds no cloud point.

  Why back off instead of rejecting: the sampled point lies on a surface, and the centred
  hand's fingers reach ``finger_depth / 2`` past it, so for nearly every point on a face the
  centred hand is inside that face (every head-on approach to a flat face is). Rejecting
  those would leave no hypotheses where a grasp is most plausible. Backing off the least
  amount keeps the closing region as near the sampled point as the cloud allows, and the
  result is a pose where "some part of [the hand] contacts the point cloud", which is what
  the paper's push produces.

  How far: by default both ``max_back`` and ``max_forward`` are ``finger_depth / 2 + step``,
  so the sampled point ends within the closing region's depth (``|z_G| <= finger_depth / 2``)
  or less than one step in front of the fingertips: the hypothesis stays a grasp *at* the
  sampled point, which is what the proposal network sees centred in its crop. (From a cloud
  point the forward push always ends in time: the palm meets that very point at
  ``s = finger_depth / 2``.) Allowing more back-off finds more collision-free hands with
  points in the closing region, but they hold what lies in front of the sampled point; on
  the benchmark's rendered table scene (``benchmarks/bench_hypotheses.py``, camera 45 deg
  down), a back-off of up to ``finger_depth`` gives 6325 valid hands of 19,600 instead of
  4690, the 1635 more all with the sampled point 3.5 to 21.5 mm in front of the fingertips.

  The result is exactly that of the step search above (up to floating-point ties of a point
  exactly on a box face at a lattice offset), computed without stepping: each cloud point in
  the hand's swept box covers one interval of colliding offsets (a finger-strip point
  ``[z - d/2, z + d/2 + p]``, a point between the fingers ``[z + d/2, z + d/2 + p]``, in
  terms of its z_G in the centred frame, finger depth d, palm depth p) and one interval of
  offsets where it lies in the closing region (``[z - d/2, z + d/2]`` between the fingers);
  a difference array over the lattice gives both for every offset in one pass over the
  points (numba, parallel over hands, the points bucketed in a
  :class:`stack.geometry.hand_collision.PointGrid`).

Building blocks (numba, inlined into the kernels that use them)
  The rule is written once, point by point and hand by hand, and every push kernel is made of
  it: :func:`swept_box` and :func:`point_in_swept_box` (which points count),
  :func:`add_collision_offsets` and :func:`add_closing_offsets` (one point's intervals, added
  to difference arrays over the lattice), :func:`resolve_offset` (the pushed offset and
  status from the collision counts), :func:`closing_region_empty` (the closing region at
  that offset); :func:`push_boxes` gives a hand's boxes, grown by
  ``inflate``. :func:`push_offsets`' kernel runs them over the grid cells each hand sweeps;
  GPD's search kernel over the points near each sample that it gathered for its own tests,
  with their coordinates in G of the hand's start pose. Only which points a kernel visits
  differs (each visits at least every cloud point of the swept box) and the arithmetic of
  the coordinates (a point exactly on a box face at a lattice offset may tie differently).
  numba's on-disk cache of a kernel is checked against its own file only: after editing a
  building block, delete the ``__pycache__`` of the modules whose kernels use it (GPD's), or
  run ``python -m stack.warm_up --fresh`` (``venv-run`` does after any change to a module
  that uses numba: :mod:`stack.io.numba_cache`).

Options of :func:`push_offsets` the other callers need
  - ``paired``: centre i goes with rotation i only (N hands), instead of every (centre,
    rotation) combination (:func:`push_pairs`).
  - ``no_contact="farthest"``: a hand whose centred pose is free and that touches nothing within
    ``max_forward`` ends at the farthest lattice offset instead of being invalid (GPD's
    deepening: a hand goes as deep as ``max_bite`` when nothing stops it); its status is then
    VALID or EMPTY_CLOSING_REGION by its closing region there. The default, ``"invalid"``,
    is the rule above.
  - ``inflate``: every finger and palm box grows by this much on every side (as
    :func:`stack.geometry.hand_collision.hand_collides`'s ``inflate``), so that a point on a box
    face in floating-point round-off counts as a collision (GPD's 1e-9 m); the closing region
    keeps its size.
  - the hand's boxes are those of ``hand``: a caller that searches with a longer palm (GPD's
    ``palm_clearance``) passes ``dataclasses.replace(hand, palm_depth=...)``.

The hand's body (:attr:`HandGeometry.body`: the 2F-85's chassis and wrist camera, 50 mm and
more behind G) is not swept: :func:`push_offsets` tests it at the pushed pose of every VALID
hand (:func:`stack.geometry.hand_collision.body_collides`), and a hand whose body meets the
cloud there is BODY_COLLISION, not pushed less. The push moves a hand at most ``finger_depth /
2 + step`` (24.5 mm) either way, so a body in the cloud at the pushed pose stays there at every
offset the push could choose instead, save near the range's ends; sweeping it would make every
hand visit the cells of the body's much larger bounds (GPD's search kernel, which has its own
push, does not test the body: its hands meet the whole hand in the selection's check).

Status codes (one per hand): VALID, EMPTY_CLOSING_REGION, NO_CONTACT, NO_FREE_OFFSET,
BODY_COLLISION (:data:`STATUS_NAMES`).

Units: metres.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from stack.geometry.hand import HandGeometry
from stack.geometry.hand_collision import PointGrid, _cell_ranges, as_grid, body_collides

# push_offsets status codes, one per hand.
VALID = 0
EMPTY_CLOSING_REGION = 1   # the pushed hand's closing region holds no cloud point
NO_CONTACT = 2             # centred pose free and nothing touched within max_forward
NO_FREE_OFFSET = 3         # centred pose in collision and still so at every offset back to max_back
BODY_COLLISION = 4         # pushed by the fingers and palm, but the hand's body meets the cloud there
STATUS_NAMES = {VALID: "valid", EMPTY_CLOSING_REGION: "empty closing region",
                NO_CONTACT: "no contact within max_forward",
                NO_FREE_OFFSET: "no free offset within max_back",
                BODY_COLLISION: "the hand's body collides at the pushed pose"}

#: Values of push_offsets' ``no_contact``.
NO_CONTACT_MODES = ("invalid", "farthest")

# --------------------------------------------------------------------------------------------
# The rule, point by point and hand by hand: the building blocks of every push kernel.
#
# A push kernel visits the cloud points near a hand, takes each one's coordinates (x, |y|, z)
# in G of the hand's start pose (offset 0), and for those in the swept box
# (point_in_swept_box) adds the lattice offsets at which the point is in a finger or the palm
# (add_collision_offsets) and, if it needs the closing region, those at which the point is in
# it (add_closing_offsets), to difference arrays over the lattice -k_back..k_fwd (index
# k + k_back, k_back + k_fwd + 2 entries, zeroed). resolve_offset then gives the pushed offset
# and status from the collision array, closing_region_empty whether a VALID one is in fact
# EMPTY_CLOSING_REGION. _push_kernel does this over the grid cells of each hand's swept box;
# GPD's search kernel (stack.detection.gpd) over the points it gathered per sample. The boxes
# (push_boxes) are the hand's, each grown by inflate.


def push_boxes(hand: HandGeometry, inflate: float = 0.0) -> tuple[float, ...]:
    """The boxes of ``hand`` in G as the push kernels take them, finger and palm boxes grown
    by ``inflate`` on every side, the closing region not: ``(a_in, a_out, hh, tip, base, front,
    pd, od2, a_cr, hh_cr, fd_cr)`` (see :func:`add_collision_offsets`,
    :func:`add_closing_offsets`)."""
    a, e = 0.5 * hand.max_aperture, float(inflate)
    fd, hh = 0.5 * hand.finger_depth, 0.5 * hand.hand_height
    return (a - e, a + hand.finger_width + e, hh + e, fd + e, fd + e, fd - e,
            hand.palm_depth + 2.0 * e, 0.5 * hand.outer_diameter + e, a, hh, fd)


@njit(inline="always")
def swept_box(a_out, tip, front, pd, od2, step, k_back, k_fwd):
    """``(y_max, z_lo, z_hi)``: the box in G (of the start pose) swept by the fingers and the
    palm over the offsets -k_back..k_fwd, ``|y| <= y_max``, ``z_lo <= z <= z_hi`` (and
    ``|x| <= hh``)."""
    y_max = max(a_out, od2)
    z_lo = -k_back * step - front - pd
    z_hi = k_fwd * step + tip
    return y_max, z_lo, z_hi


@njit(inline="always")
def point_in_swept_box(x, y, z, hh, y_max, z_lo, z_hi):
    """Whether a point at (x, y = |y_G|, z) in G of the start pose is in the swept box (only
    such points count)."""
    return not (abs(x) > hh or y > y_max or z < z_lo or z > z_hi)


@njit(inline="always")
def _add_offsets(diff, lo, hi, inv_step, k_back, k_fwd):
    """Adds the lattice offsets k with ``lo <= k step <= hi`` (clipped to -k_back..k_fwd) to
    the difference array ``diff``."""
    klo = int(np.ceil(lo * inv_step))
    khi = int(np.floor(hi * inv_step))
    klo = max(klo, -k_back)
    khi = min(khi, k_fwd)
    if klo <= khi:
        diff[klo + k_back] += 1
        diff[khi + k_back + 1] -= 1


@njit(inline="always")
def add_collision_offsets(coll, y, z, a_in, a_out, tip, base, front, pd, od2, inv_step,
                          k_back, k_fwd):
    """Adds to ``coll`` the offsets at which a point of the swept box at (y = |y_G|, z) in G of
    the start pose is inside a finger or the palm: the hand at offset s sees it at z_G = z - s.

    The boxes in G: fingers ``a_in <= |y| <= a_out``, ``-base <= z <= tip``; palm
    ``|y| <= od2``, ``-front - pd <= z <= -front`` (``front <= base``, so a point in both lanes
    collides over one interval of offsets); both ``|x| <= hh`` (point_in_swept_box)."""
    in_finger = y >= a_in and y <= a_out
    in_palm = y <= od2
    lo = 1.0
    hi = -1.0
    if in_finger:
        lo = z - tip
        hi = z + front + pd if in_palm else z + base
    elif in_palm:
        lo = z + front
        hi = z + front + pd
    if lo <= hi:
        _add_offsets(coll, lo, hi, inv_step, k_back, k_fwd)


@njit(inline="always")
def add_closing_offsets(occ, x, y, z, a_cr, hh_cr, fd_cr, inv_step, k_back, k_fwd):
    """Adds to ``occ`` the offsets at which a point of the swept box at (x, y = |y_G|, z) in G
    of the start pose is in the closing region ``|y| <= a_cr``, ``|x| <= hh_cr``,
    ``|z| <= fd_cr``."""
    if y <= a_cr and abs(x) <= hh_cr:  # between the pads: in it for |z - s| <= fd_cr
        _add_offsets(occ, z - fd_cr, z + fd_cr, inv_step, k_back, k_fwd)


@njit(inline="always")
def resolve_offset(coll, k_back, k_fwd, farthest):
    """The push from the collision difference array ``coll`` (summed in place into counts):
    ``(j, status)``, the pushed offset's index j (offset ``j - k_back``; ``k_back``, offset 0,
    when the push found none) and VALID, NO_CONTACT or NO_FREE_OFFSET (the closing region is
    the caller's: VALID becomes EMPTY_CLOSING_REGION where :func:`closing_region_empty`).

    Centred pose free: the last free offset before the first colliding one (``farthest``: the
    farthest offset when none collides, else NO_CONTACT); in collision: the first free offset
    backwards (none: NO_FREE_OFFSET)."""
    n_lat = k_back + k_fwd + 1
    for j in range(1, n_lat + 1):
        coll[j] += coll[j - 1]
    j0 = k_back
    status = VALID
    kstar = j0
    if coll[j0] == 0:            # centred pose free: push forward
        j = j0 + 1
        while j < n_lat and coll[j] == 0:
            j += 1
        if j < n_lat:
            kstar = j - 1
        elif farthest:
            kstar = n_lat - 1
        else:
            status = NO_CONTACT
    else:                        # centred pose in collision: back off
        j = j0 - 1
        while j >= 0 and coll[j] > 0:
            j -= 1
        if j < 0:
            status = NO_FREE_OFFSET
        else:
            kstar = j
    return kstar, status


@njit(inline="always")
def closing_region_empty(occ, j):
    """Whether the closing region holds no point at the offset of index j, from the closing
    difference array ``occ`` (left as it is)."""
    total = 0
    for i in range(j + 1):
        total += occ[i]
    return total == 0


@njit(cache=True, parallel=True)
def _push_kernel(pts, origin, cs, dims, cell_start, centers, rotations, a_in, a_out, hh, tip, base,
                 front, pd, od2, a_cr, hh_cr, fd_cr, step, k_back, k_fwd, farthest, out_k,
                 out_status, paired):
    """Per hand (center i, rotation r; n = i * R + r, or i = r = n when ``paired``):
    lattice offset k* and status, by the building blocks above over the grid cells of the
    hand's swept box. The boxes in G: :func:`add_collision_offsets`,
    :func:`add_closing_offsets`. ``farthest``: a free centred hand that touches nothing ends
    at k_fwd instead of NO_CONTACT."""
    n_c = centers.shape[0]
    n_r = rotations.shape[0]
    n_lat = k_back + k_fwd + 1
    ny, nz = dims[1], dims[2]
    inv_step = 1.0 / step
    inv_cs = 1.0 / cs
    y_max, z_lo, z_hi = swept_box(a_out, tip, front, pd, od2, step, k_back, k_fwd)
    bz = 0.5 * (z_lo + z_hi)
    bhz = 0.5 * (z_hi - z_lo)
    # Paired: i = r = n; else i = n // R, r = n % R (integer arithmetic keeps numba's
    # parallel loop free of branches on the index types).
    n_total = n_c if paired else n_c * n_r
    div = 1 if paired else n_r
    mod = n_total + 1 if paired else n_r
    for n in prange(n_total):
        i = n // div
        r = n % mod
        R = rotations[r]
        t = centers[i]
        coll = np.zeros(n_lat + 1, np.int32)   # difference arrays over the lattice
        occ = np.zeros(n_lat + 1, np.int32)
        rg = _cell_ranges(R, t, 0.0, 0.0, bz, hh, y_max, bhz, origin, cs, dims)
        # Column culling: the swept box is |u_j . (p - c)| <= h_j for its axes u_j (the
        # columns of R) about its centre c. Over one grid column (a cell's x-y square, all z)
        # each slab j bounds z; their intersection (a superset of the exact range) picks the
        # column's cells. The cloud of one view is nearly a surface along z_C, so this skips
        # most cells of the box's axis-aligned bounds when the approach is oblique.
        cx = t[0] + R[0, 2] * bz
        cy = t[1] + R[1, 2] * bz
        cz = t[2] + R[2, 2] * bz
        slab = np.empty((3, 6))   # per axis j: uy, min(0, uy cs), span, h, 1/uz (0: flat), x term
        for j in range(3):
            ux, uy, uz = R[0, j], R[1, j], R[2, j]
            slab[j, 0] = uy
            slab[j, 1] = min(0.0, uy * cs)
            slab[j, 2] = (abs(ux) + abs(uy)) * cs
            slab[j, 3] = hh if j == 0 else (y_max if j == 1 else bhz)
            slab[j, 4] = 1.0 / uz if abs(uz) > 1e-9 else 0.0
        for ix in range(rg[0], rg[1] + 1):
            x0 = origin[0] + ix * cs
            for j in range(3):
                ux = R[0, j]
                slab[j, 5] = ux * (x0 - cx) + min(0.0, ux * cs)
            for iy in range(rg[2], rg[3] + 1):
                y0 = origin[1] + iy * cs
                zmin = -1e300
                zmax = 1e300
                empty = False
                for j in range(3):
                    w_lo = slab[j, 5] + slab[j, 0] * (y0 - cy) + slab[j, 1]
                    w_hi = w_lo + slab[j, 2]
                    h = slab[j, 3]
                    inv = slab[j, 4]
                    if inv == 0.0:
                        if w_lo > h or w_hi < -h:
                            empty = True
                        continue
                    if inv > 0.0:
                        lo = (-h - w_hi) * inv
                        hi = (h - w_lo) * inv
                    else:
                        lo = (h - w_lo) * inv
                        hi = (-h - w_hi) * inv
                    zmin = max(zmin, lo)
                    zmax = min(zmax, hi)
                if empty or zmin > zmax:
                    continue
                iz0 = max(rg[4], int(np.floor((zmin + cz - origin[2]) * inv_cs)))
                iz1 = min(rg[5], int(np.floor((zmax + cz - origin[2]) * inv_cs)))
                if iz0 > iz1:
                    continue
                base_q = (ix * ny + iy) * nz
                for q in range(cell_start[base_q + iz0], cell_start[base_q + iz1 + 1]):
                    dx = pts[q, 0] - t[0]
                    dy = pts[q, 1] - t[1]
                    dz = pts[q, 2] - t[2]
                    # The coordinates in G one by one, each tested before the next is computed
                    # (point_in_swept_box's tests, in its order).
                    x = R[0, 0] * dx + R[1, 0] * dy + R[2, 0] * dz
                    if abs(x) > hh:
                        continue
                    y = abs(R[0, 1] * dx + R[1, 1] * dy + R[2, 1] * dz)
                    if y > y_max:
                        continue
                    z = R[0, 2] * dx + R[1, 2] * dy + R[2, 2] * dz
                    if not point_in_swept_box(x, y, z, hh, y_max, z_lo, z_hi):
                        continue
                    add_collision_offsets(coll, y, z, a_in, a_out, tip, base, front, pd, od2,
                                          inv_step, k_back, k_fwd)
                    add_closing_offsets(occ, x, y, z, a_cr, hh_cr, fd_cr, inv_step, k_back, k_fwd)
        kstar, status = resolve_offset(coll, k_back, k_fwd, farthest)
        if status == VALID and closing_region_empty(occ, kstar):
            status = EMPTY_CLOSING_REGION
        out_k[n] = kstar - k_back
        out_status[n] = status


def _lattice_count(distance: float, step: float) -> int:
    """Number of whole steps in ``distance`` (a distance that is a multiple of step counts it)."""
    return int(np.floor(distance / step + 1e-9))


def push_offsets(points_C, centers_C: np.ndarray, rotations: np.ndarray, hand: HandGeometry, *,
                 step: float = 0.002, max_back: float | None = None,
                 max_forward: float | None = None, grid: PointGrid | None = None,
                 paired: bool = False, no_contact: str = "invalid", inflate: float = 0.0,
                 body: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The push of :func:`push_to_contact`, as offsets along the approach and a reason.

    Arguments as for :func:`push_to_contact`, and:
      paired: centre i goes with rotation i only (K == R); the results are (K,) instead of (K, R).
      no_contact: ``"invalid"`` (the rule): a free centred hand that touches nothing within
        ``max_forward`` is NO_CONTACT; ``"farthest"``: it ends at the farthest lattice offset
        (``floor(max_forward / step) * step``), VALID or EMPTY_CLOSING_REGION by its closing
        region there.
      inflate: grows every finger and palm box by this much on every side (metres, >= 0), as
        :func:`stack.geometry.hand_collision.hand_collides` does; the closing region is unchanged.
      hand: its boxes are the ones pushed (pass ``dataclasses.replace(hand, palm_depth=...)``
        for a longer palm).
      body: test the hand's body parts at each VALID hand's pushed pose (module docstring);
        False: the fingers and the palm only.

    Returns:
      ``(offsets, status)``: (K, R) float offsets s (metres, multiples of ``step``) of G's
      origin from the centre along z_G (the pose is ``c + s z_G``; s < 0 backed off); (K, R)
      int8 status: VALID, EMPTY_CLOSING_REGION, NO_CONTACT, NO_FREE_OFFSET or
      BODY_COLLISION. The offset is that of the pushed pose whenever the push found one
      (VALID, EMPTY_CLOSING_REGION, BODY_COLLISION), else 0.
    """
    step = float(step)
    if not step > 0:
        raise ValueError(f"push_offsets: step must be > 0, got {step}")
    if step > hand.palm_depth:
        # Every colliding interval is at least palm_depth long, which is what lets the
        # lattice search see every contact; a coarser step could jump through the palm.
        raise ValueError(f"push_offsets: step {step} m is coarser than the palm depth {hand.palm_depth} m")
    if no_contact not in NO_CONTACT_MODES:
        raise ValueError(f"push_offsets: no_contact must be one of {NO_CONTACT_MODES}, got {no_contact!r}")
    inflate = float(inflate)
    if not 0.0 <= inflate < np.inf:
        raise ValueError(f"push_offsets: inflate must be >= 0, got {inflate}")
    reach = 0.5 * hand.finger_depth + step   # the default (module docstring: "How far")
    max_back = reach if max_back is None else float(max_back)
    max_forward = reach if max_forward is None else float(max_forward)
    if max_back < 0 or max_forward < 0:
        raise ValueError("push_offsets: max_back and max_forward must be >= 0")
    centers = np.ascontiguousarray(np.asarray(centers_C, dtype=float).reshape(-1, 3))
    rots = np.ascontiguousarray(np.asarray(rotations, dtype=float).reshape(-1, 3, 3))
    err = np.abs(np.einsum("nji,njk->nik", rots, rots) - np.eye(3)).max(initial=0.0)
    if err > 1e-6 or (len(rots) and np.linalg.det(rots).min() < 0):
        raise ValueError("push_offsets: rotations must be proper rotation matrices R_CG")
    if grid is None:
        grid = as_grid(points_C)
    elif points_C is not None and len(grid) != len(points_C):
        raise ValueError(f"push_offsets: grid holds {len(grid)} points, the cloud {len(points_C)}")
    n_c, n_r = len(centers), len(rots)
    if paired and n_c != n_r:
        raise ValueError(f"push_offsets: paired needs as many centres as rotations, got {n_c} and {n_r}")
    shape = (n_c,) if paired else (n_c, n_r)
    n_total = n_c if paired else n_c * n_r
    k_back, k_fwd = _lattice_count(max_back, step), _lattice_count(max_forward, step)
    farthest = no_contact == "farthest"
    out_k = np.zeros(n_total, np.int64)
    out_status = np.zeros(n_total, np.int8)
    if n_total == 0:
        return np.zeros(shape), out_status.reshape(shape)
    if len(grid) == 0:   # nothing to touch: every centred hand is free and meets nothing
        if farthest:
            out_k[:] = k_fwd
            out_status[:] = EMPTY_CLOSING_REGION
        else:
            out_status[:] = NO_CONTACT
    else:
        # The boxes in G (module docstring of stack.geometry.hand), each grown by inflate.
        _push_kernel(grid.points, grid.origin, grid.cell_size, grid.dims, grid.cell_start,
                     centers, rots, *push_boxes(hand, inflate), step, k_back, k_fwd, farthest,
                     out_k, out_status, bool(paired))
        if body and hand.body:
            valid = np.flatnonzero(out_status == VALID)
            if len(valid):
                i, r = (valid, valid) if paired else np.divmod(valid, n_r)
                poses = np.zeros((len(valid), 4, 4))
                poses[:, :3, :3] = rots[r]
                poses[:, :3, 3] = centers[i] + (out_k[valid] * step)[:, None] * rots[r, :, 2]
                poses[:, 3, 3] = 1.0
                hit = body_collides(grid, poses, hand, inflate=inflate)
                out_status[valid[hit]] = BODY_COLLISION
    return (out_k * step).reshape(shape), out_status.reshape(shape)


def push_to_contact(points_C, centers_C: np.ndarray, rotations: np.ndarray, hand: HandGeometry, *,
                    step: float = 0.002, max_back: float | None = None,
                    max_forward: float | None = None, grid: PointGrid | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Centres the closing region on each point and pushes the hand along its approach to contact.

    See the module docstring for the exact rule (push forward from a free centred pose, back
    off from a colliding one, both on the lattice ``k * step``; invalid without a contact, a
    free offset, or a point in the closing region).

    Args:
      points_C: (M, 3) cloud in the camera frame C, metres (may be None when ``grid`` is given).
      centers_C: (K, 3) sampled points in C, metres: where each closing region is centred.
      rotations: (R, 3, 3) orientations R_CG (for instance :func:`orientation_set`).
      hand: the hand geometry; fingers fully open.
      step: lattice spacing of the offsets along the approach, metres (<= palm_depth): the
        pushed hand stops within one step short of touching.
      max_back: farthest back-off from the centred pose, metres (default
        ``finger_depth / 2 + step``: the sampled point ends at most a step beyond the tips).
      max_forward: farthest push forward from the centred pose, metres (default
        ``finger_depth / 2 + step``; from a sampled cloud point the palm meets that very
        point at ``finger_depth / 2``, so the default never binds there).
      grid: a :class:`stack.geometry.hand_collision.PointGrid` of ``points_C``, to reuse one across calls.
    Returns:
      ``(poses, valid)``: (K, R, 4, 4) poses X_CG (G's origin at ``c + s z_G``, rotation
      R_CG) and (K, R) bool. An invalid hypothesis's pose is the pushed one if the push ended
      (closing region empty), else the centred one.
    """
    offsets, status = push_offsets(points_C, centers_C, rotations, hand, step=step,
                                   max_back=max_back, max_forward=max_forward, grid=grid)
    centers = np.asarray(centers_C, dtype=float).reshape(-1, 3)
    rots = np.asarray(rotations, dtype=float).reshape(-1, 3, 3)
    n_c, n_r = len(centers), len(rots)
    poses = np.zeros((n_c, n_r, 4, 4))
    poses[..., :3, :3] = rots[None]
    poses[..., :3, 3] = centers[:, None, :] + offsets[..., None] * rots[None, :, :, 2]
    poses[..., 3, 3] = 1.0
    return poses, status == VALID


def push_pairs(points_C, centers_C: np.ndarray, rotations: np.ndarray, hand: HandGeometry, *,
               step: float = 0.002, max_back: float | None = None,
               max_forward: float | None = None, grid: PointGrid | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`push_to_contact` for N (centre, orientation) pairs instead of every combination.

    Args:
      centers_C: (N, 3) points in C; rotations: (N, 3, 3) R_CG, hand i = (centre i, rotation i).
      Others as for :func:`push_to_contact`.
    Returns:
      ``(poses, valid)``: (N, 4, 4) X_CG and (N,) bool, identical to the matching entries of
      :func:`push_to_contact` over all combinations.
    """
    offsets, status = push_offsets(points_C, centers_C, rotations, hand, step=step,
                                   max_back=max_back, max_forward=max_forward, grid=grid,
                                   paired=True)
    centers = np.asarray(centers_C, dtype=float).reshape(-1, 3)
    rots = np.asarray(rotations, dtype=float).reshape(-1, 3, 3)
    poses = np.zeros((len(centers), 4, 4))
    poses[:, :3, :3] = rots
    poses[:, :3, 3] = centers + offsets[:, None] * rots[:, :, 2]
    poses[:, 3, 3] = 1.0
    return poses, status == VALID


__all__ = ["BODY_COLLISION", "EMPTY_CLOSING_REGION", "NO_CONTACT", "NO_CONTACT_MODES", "NO_FREE_OFFSET",
           "STATUS_NAMES", "VALID", "push_offsets", "push_pairs", "push_to_contact"]
