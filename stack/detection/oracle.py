"""Ground-truth oracle grasp detector: grasps from the true meshes and poses of the objects.

It stands behind the same interface as the learned detectors (scored grasps out, as
:class:`stack.geometry.grasp.Grasps` in the world frame W) and exists to prove the motion stack: if the
robot fails with oracle grasps, the fault is downstream of detection.

For each object (mesh in its frame O, pose X_WO):

  1. sample its surface (about one point per ``surface_spacing**2``, with outward face normals)
     and the surfaces of all the other objects, into W;
  2. contact pairs: from seed points p1 whose normal n1 is not too steep to be grasped within
     the approach cone, cast a ray from p1 along -n1 through the mesh; the first hit is p2 with
     outward normal n2. Keep pairs with ``|p2 - p1| + 2 * finger_margin <= max_aperture`` and
     both normals inside the friction cone (half-angle atan(mu)) of the line d = (p2 - p1)/|.|:
     ``-n1 . d >= cos(atan(mu))`` and ``n2 . d >= cos(atan(mu))``;
  3. grasp frames: origin on the midpoint's line, y_G = d, approaches z_G perpendicular to d at
     angles of -60..60 deg (step ``approach_step_deg``) about d from the most downward one, kept
     if ``z_G . (0, 0, -1) >= cos(approach_cone_deg)``; the contacts at depths
     z_c in {0, +-1/2, +-1} x pad_half_depth along the fingers (G's z of the contacts);
  4. table: if any corner of the whole hand (fingers fully open, palm, body: the chassis and
     the wrist camera) would be below ``table_z + table_clearance``, the hand is backed off
     along -z_G until none is; the contacts move towards the fingertips, and the candidate is
     dropped if they would leave the pads (``|z_c| > pad_half_depth``);
  5. collisions: the whole hand (fingers fully open, palm, body; inflated by half the sample
     spacing) against the samples of ALL objects; candidates whose closing region holds another object's
     points are dropped too (they would grasp two objects);
  6. consistency: :func:`stack.groundtruth.antipodal.antipodal_check` on the object's samples must label
     the grasp positive;
  7. score in [0, 1] = 0.4 verticality + 0.2 contacts centred on the pads + 0.2 width well
     inside the aperture + 0.2 friction margin (each term in [0, 1], defined in
     :meth:`OracleGraspPlanner._scores`); the best depth per (pair, approach), then greedy
     suppression of near-duplicates, then the top ``max_grasps_per_object``.

The opening width of a grasp is the symmetric opening needed to clear the object's points in
the closing region, ``2 * max(|y_min|, |y_max|)`` in G, plus ``2 * finger_margin``, at most
``max_aperture`` (the 2F-85 closes symmetrically about G).

Units: metres, radians unless a name says deg. Deterministic for a seed.
"""
from __future__ import annotations

import math

import numpy as np
import trimesh
from numba import njit, prange

from stack.detection.interface import DetectorError, GraspDetector, Observation
from stack.geometry.grasp import Grasps
from stack.geometry.hand import HandGeometry
from stack.geometry.hand_collision import (
    PointGrid,
    closing_region_any,
    closing_region_points,
    hand_collides,
    hand_corners_G,
)
from stack.groundtruth.antipodal import (
    DEFAULT_CONTACT_DISTANCE,
    antipodal_check,
    sample_surface,
    transform_points,
)

_DOWN_W = np.array([0.0, 0.0, -1.0])


@njit(cache=True, parallel=True)
def _first_hits(tris, origins, dirs, t_min, farthest=False):
    """Möller-Trumbore: the nearest (or, with ``farthest``, the farthest) hit at distance
    > t_min of each ray; -1 / inf if none.

    tris (F, 3, 3), origins and dirs (K, 3) in one frame; dirs unit. Returns (t (K,), face (K,)).
    """
    n_rays = origins.shape[0]
    t_out = np.full(n_rays, np.inf)
    f_out = np.full(n_rays, -1, np.int64)
    for r in prange(n_rays):
        ox, oy, oz = origins[r, 0], origins[r, 1], origins[r, 2]
        dx, dy, dz = dirs[r, 0], dirs[r, 1], dirs[r, 2]
        best = np.inf
        far = -1.0
        best_f = -1
        for f in range(tris.shape[0]):
            e1x = tris[f, 1, 0] - tris[f, 0, 0]
            e1y = tris[f, 1, 1] - tris[f, 0, 1]
            e1z = tris[f, 1, 2] - tris[f, 0, 2]
            e2x = tris[f, 2, 0] - tris[f, 0, 0]
            e2y = tris[f, 2, 1] - tris[f, 0, 1]
            e2z = tris[f, 2, 2] - tris[f, 0, 2]
            px = dy * e2z - dz * e2y
            py = dz * e2x - dx * e2z
            pz = dx * e2y - dy * e2x
            det = e1x * px + e1y * py + e1z * pz
            if abs(det) < 1e-15:
                continue
            inv = 1.0 / det
            sx = ox - tris[f, 0, 0]
            sy = oy - tris[f, 0, 1]
            sz = oz - tris[f, 0, 2]
            u = (sx * px + sy * py + sz * pz) * inv
            if u < 0.0 or u > 1.0:
                continue
            qx = sy * e1z - sz * e1y
            qy = sz * e1x - sx * e1z
            qz = sx * e1y - sy * e1x
            v = (dx * qx + dy * qy + dz * qz) * inv
            if v < 0.0 or u + v > 1.0:
                continue
            t = (e2x * qx + e2y * qy + e2z * qz) * inv
            if t <= t_min:
                continue
            if farthest:
                if t > far:
                    far = t
                    best = t
                    best_f = f
            elif t < best:
                best = t
                best_f = f
        t_out[r] = best
        f_out[r] = best_f
    return t_out, f_out


class OracleGraspPlanner:
    """Grasps on known objects from their true meshes and poses (see the module docstring).

    Args:
      hand: the hand geometry.
      friction_coefficient: mu of the friction cones (half-angle atan(mu)); 0.5 by default.
      table_clearance: every hand corner stays at least this far above the table (m).
      max_grasps_per_object: at most this many grasps per object, best first.
      approach_cone_deg: approaches within this angle of straight down (deg).
      seed: seed of the default random generator of :meth:`plan`.
      finger_margin: clearance per side added to the needed opening (m); a pair also needs
        ``width + 2 * finger_margin <= max_aperture``.
      surface_spacing: mean spacing of the surface samples (m).
      num_seeds: contact seeds (rays) per object.
      approach_step_deg: spacing of the approach angles about the closing axis (deg).
      pad_half_depth: contacts must lie within this distance (m) of the finger's mid-depth
        along z_G (the 2F-85's pads are 37.5 mm long: 0.01875).
      contact_distance: soft-contact distance for the antipodal consistency check (m).
      nms_distance, nms_angle_deg: a grasp within this distance (m) and angle (deg, both
        axes) of a better one of the same object is dropped as a near-duplicate.
      preshape: the gripper opens only to the grasp's width (needed opening + 2 finger_margin)
        before the approach, so collisions are checked for that hand, and only other objects'
        points between those fingers reject a grasp (True); or fully open (False).
      approach_distance: the hand is also collision-checked this far back along the approach
        (m), the volume that the straight-line approach sweeps; 0 checks the final pose only.
      min_grasp_depth: the object must reach at least this far (m) along the approach inside
        the closing region, so that the pads hold a face, not a tip or an edge.
    """

    def __init__(self, hand: HandGeometry, *, friction_coefficient: float = 0.5,
                 table_clearance: float = 0.005, max_grasps_per_object: int = 20,
                 approach_cone_deg: float = 60.0, seed: int = 0,
                 finger_margin: float = 0.005, surface_spacing: float = 0.002,
                 num_seeds: int = 64, approach_step_deg: float = 20.0,
                 pad_half_depth: float = 0.01875,
                 contact_distance: float = DEFAULT_CONTACT_DISTANCE,
                 nms_distance: float = 0.005, nms_angle_deg: float = 15.0,
                 preshape: bool = True, approach_distance: float = 0.10,
                 min_grasp_depth: float = 0.012):
        if not 0.0 < approach_cone_deg <= 90.0:
            raise ValueError(f"approach_cone_deg must be in (0, 90], got {approach_cone_deg}")
        if not 0.0 < pad_half_depth <= 0.5 * hand.finger_depth:
            raise ValueError(f"pad_half_depth must be in (0, finger_depth / 2], got {pad_half_depth}")
        self.hand = hand
        self.friction_coefficient = float(friction_coefficient)
        self.table_clearance = float(table_clearance)
        self.max_grasps_per_object = int(max_grasps_per_object)
        self.approach_cone_deg = float(approach_cone_deg)
        self.seed = int(seed)
        self.finger_margin = float(finger_margin)
        self.surface_spacing = float(surface_spacing)
        self.num_seeds = int(num_seeds)
        self.approach_step_deg = float(approach_step_deg)
        self.pad_half_depth = float(pad_half_depth)
        self.contact_distance = float(contact_distance)
        self.nms_distance = float(nms_distance)
        self.nms_angle_deg = float(nms_angle_deg)
        self.preshape = bool(preshape)
        self.approach_distance = float(approach_distance)
        self.min_grasp_depth = float(min_grasp_depth)
        self._cos_cone = math.cos(math.atan(self.friction_coefficient))
        self._cos_approach = math.cos(math.radians(self.approach_cone_deg))
        self._corners_G = hand_corners_G(hand)

    # ----------------------------------------------------------------------------------------

    def plan(self, objects, table_z: float, *, rng: np.random.Generator | None = None) -> Grasps:
        """Scored grasps on every object, in the world frame W.

        Args:
          objects: list of ``(mesh_O, X_WO, name)``: each object's true mesh in its frame O
            (trimesh, metres; watertight with outward face normals, as trimesh makes them),
            its 4x4 pose in W, and its name.
          table_z: height of the table's top surface in W (m); W's z is up.
          rng: random generator for the surface samples and seeds; default
            ``np.random.default_rng(seed)``, fresh at each call (so repeated calls agree).
        Returns:
          Grasps in frame "W", per object at most ``max_grasps_per_object`` best first, objects
          in input order; ``info["object_index"]`` (int) and ``info["object_name"]`` (str).
          An object without a feasible grasp contributes none.
        """
        if rng is None:
            rng = np.random.default_rng(self.seed)
        hand = self.hand
        samples_O, samples_W = [], []
        for mesh_O, X_WO, _ in objects:
            p_O, n_O = sample_surface(mesh_O, self.surface_spacing, int(rng.integers(2**31)))
            samples_O.append((p_O, n_O))
            samples_W.append(transform_points(X_WO, p_O, n_O))
        if not objects:
            return self._empty()
        scene_points_W = np.concatenate([p for p, _ in samples_W])
        scene_object = np.concatenate([np.full(len(p), i) for i, (p, _) in enumerate(samples_W)])
        scene_grid = PointGrid.build(scene_points_W)

        batches = []
        for i, (mesh_O, X_WO, name) in enumerate(objects):
            cand = self._candidates(mesh_O, np.asarray(X_WO, float), samples_O[i], table_z, rng)
            if cand is None:
                continue
            poses, z_contact, friction, group = cand
            if not self.preshape:
                keep = ~self._collides(scene_grid, poses, None)
                poses, z_contact, friction, group = poses[keep], z_contact[keep], friction[keep], group[keep]
                if not len(poses):
                    continue
            p_W, n_W = samples_W[i]
            check = antipodal_check(p_W, n_W, poses, hand,
                                    friction_coefficient=self.friction_coefficient,
                                    contact_distance=self.contact_distance,
                                    check_collision=not self.preshape)
            half_open = 0.5 * check.width + np.abs(check.y_center)
            widths = 2.0 * half_open + 2.0 * self.finger_margin
            keep = check.labels & (widths <= hand.max_aperture + 1e-12)
            if self.preshape and keep.any():
                # The fingers open only to the needed width plus margins: check that hand, and
                # that no other object lies between those fingers.
                k = np.flatnonzero(keep)
                bad = self._collides(scene_grid, poses[k], widths[k] - 2.0 * self.finger_margin)
                bad |= self._alien_between(scene_points_W, scene_object, i, poses[k], widths[k])
                keep[k[bad]] = False
            elif keep.any():
                keep &= ~closing_region_any(scene_grid, poses, hand, scene_object != i)
            if keep.any() and self.min_grasp_depth > 0:
                k = np.flatnonzero(keep)
                # (a quarter of the surface samples is plenty for an extent of about a centimetre)
                keep[k[self._grasp_depth(p_W[::4], poses[k]) < self.min_grasp_depth]] = False
            if not keep.any():
                continue
            poses, widths = poses[keep], widths[keep]
            scores = self._scores(poses, z_contact[keep], widths - 2.0 * self.finger_margin,
                                  friction[keep])
            chosen = self._select(poses, scores, group[keep])
            n = len(chosen)
            batches.append(Grasps(poses[chosen], widths[chosen], scores[chosen], "W",
                                  {"object_index": np.full(n, i, dtype=np.int64),
                                   "object_name": np.array([str(name)] * n, dtype=object)}))
        if not batches:
            return self._empty()
        return Grasps.concatenate(batches)

    # ----------------------------------------------------------------------------------------

    @staticmethod
    def _empty() -> Grasps:
        return Grasps(np.zeros((0, 4, 4)), np.zeros(0), np.zeros(0), "W",
                      {"object_index": np.zeros(0, np.int64),
                       "object_name": np.zeros(0, dtype=object)})

    def _candidates(self, mesh_O: trimesh.Trimesh, X_WO: np.ndarray, samples_O, table_z: float,
                    rng: np.random.Generator):
        """Candidate grasp poses X_WG of one object before collision checks, or None.

        Returns (poses (K, 4, 4), z_contact (K,) the contacts' z in G, friction (K,) the
        worse of the two contacts' cosines to the line, group (K,) one id per (pair, approach)).
        """
        hand = self.hand
        p_O, n_O = samples_O
        if not len(p_O):
            return None
        R_WO, t_WO = X_WO[:3, :3], X_WO[:3, 3]
        n_W = n_O @ R_WO.T
        # A pair along d = -n1 admits approaches within the cone only if d is shallow enough.
        sin_cone = math.sin(math.radians(self.approach_cone_deg))
        pool = np.flatnonzero(np.abs(n_W[:, 2]) <= sin_cone + 1e-9)
        if not len(pool):
            return None
        seeds = rng.choice(pool, size=min(self.num_seeds, len(pool)), replace=False)
        seeds.sort()
        tris = np.ascontiguousarray(np.asarray(mesh_O.triangles, dtype=float))
        # Two closing directions per seed: into the surface along -n, and the same made
        # horizontal in W (tapered sides, cones, bottles: a level pair the cone still admits).
        d1_O = -n_O[seeds]
        up_O = R_WO.T @ np.array([0.0, 0.0, 1.0])
        d2_O = d1_O - (d1_O @ up_O)[:, None] * up_O
        d2_norm = np.linalg.norm(d2_O, axis=1)
        level = d2_norm > 1e-6
        d2_O = d2_O[level] / d2_norm[level, None]
        seeds = np.concatenate([seeds, seeds[level]])
        dirs_O = np.concatenate([d1_O, d2_O])
        cos1 = np.einsum("ij,ij->i", -n_O[seeds], dirs_O)     # n1 . (-d)
        # Opposite contacts: where the ray first leaves the object, and where it last does
        # (across a concave object: a ring's outer rims, a mug's body and handle).
        origins = np.ascontiguousarray(p_O[seeds])
        dirs_c = np.ascontiguousarray(dirs_O)
        t_near, f_near = _first_hits(tris, origins, dirs_c, 1e-6)
        t_far, f_far = _first_hits(tris, origins, dirs_c, 1e-6, True)
        other = (f_far >= 0) & (t_far > t_near + 1e-6)
        seeds = np.concatenate([seeds, seeds[other]])
        dirs_O = np.concatenate([dirs_O, dirs_O[other]])
        cos1 = np.concatenate([cos1, cos1[other]])
        t_hit = np.concatenate([t_near, t_far[other]])
        f_hit = np.concatenate([f_near, f_far[other]])
        ok = (f_hit >= 0) & (cos1 >= self._cos_cone)
        width = t_hit
        ok &= (width + 2.0 * self.finger_margin <= hand.max_aperture) & (width >= hand.min_aperture)
        n2_O = np.asarray(mesh_O.face_normals, dtype=float)[np.maximum(f_hit, 0)]
        cos2 = np.einsum("ij,ij->i", n2_O, dirs_O)          # n2 . d
        ok &= cos2 >= self._cos_cone
        if not ok.any():
            return None
        seeds, width, dirs_O = seeds[ok], width[ok], dirs_O[ok]
        cos2 = np.minimum(cos1[ok], cos2[ok])                 # the worse of the two contacts
        p1_W = p_O[seeds] @ R_WO.T + t_WO
        d_W = dirs_O @ R_WO.T
        centre_W = p1_W + 0.5 * width[:, None] * d_W

        # Approaches: rotate the most downward direction perpendicular to d about d.
        z_best = _DOWN_W[None, :] - (d_W @ _DOWN_W)[:, None] * d_W
        z_norm = np.linalg.norm(z_best, axis=1)
        good = z_norm >= self._cos_approach - 1e-9
        z_best = z_best / np.maximum(z_norm, 1e-12)[:, None]
        u = np.cross(d_W, z_best)
        max_phi = self.approach_cone_deg
        steps = np.arange(0.0, max_phi + 1e-9, self.approach_step_deg)
        phis = np.radians(np.concatenate([[0.0], np.repeat(steps[1:], 2) * np.tile([1, -1], len(steps) - 1)]))
        depths = np.array([0.0, 0.5, -0.5, 1.0, -1.0]) * self.pad_half_depth

        P, A, D = len(seeds), len(phis), len(depths)
        z = (np.cos(phis)[None, :, None] * z_best[:, None, :]
             + np.sin(phis)[None, :, None] * u[:, None, :])                 # (P, A, 3)
        valid = good[:, None] & (z @ _DOWN_W >= self._cos_approach - 1e-9)    # (P, A)
        y = np.broadcast_to(d_W[:, None, :], z.shape)
        x = np.cross(y, z)
        R = np.stack([x, y, z], axis=-1)                                      # (P, A, 3, 3)
        # Origin o = c - z_c z_G, then back off along -z_G to clear the table.
        z_c = np.broadcast_to(depths[None, None, :], (P, A, D)).copy()
        o = centre_W[:, None, None, :] - z_c[..., None] * z[:, :, None, :]     # (P, A, D, 3)
        corner_z = np.einsum("pak,ck->pac", R[:, :, 2, :], self._corners_G)    # (P, A, 16)
        lowest = o[..., 2] + corner_z.min(axis=-1)[:, :, None]
        deficit = np.maximum(table_z + self.table_clearance - lowest, 0.0)
        zz = z[..., 2][:, :, None]                                            # < 0 when valid
        back = np.where(deficit > 0, deficit / np.maximum(-zz, 1e-9), 0.0)
        o = o - back[..., None] * z[:, :, None, :]
        z_c = z_c + back
        valid = valid[:, :, None] & (np.abs(z_c) <= self.pad_half_depth + 1e-12)
        valid &= (deficit == 0) | (zz < -1e-9)
        if not valid.any():
            return None
        poses = np.zeros((P, A, D, 4, 4))
        poses[..., :3, :3] = R[:, :, None]
        poses[..., :3, 3] = o
        poses[..., 3, 3] = 1.0
        group = np.broadcast_to((np.arange(P)[:, None] * A + np.arange(A)[None, :])[:, :, None],
                                (P, A, D))
        friction = np.broadcast_to(cos2[:, None, None], (P, A, D))
        return poses[valid], z_c[valid], friction[valid], group[valid]

    def _collides(self, grid, poses: np.ndarray, needed_widths) -> np.ndarray:
        """Hand collision at each pose and along its approach: the hand is also checked
        ``approach_distance`` back along -z_G in steps of at most 2 cm (the straight-line
        approach sweeps that volume). ``needed_widths`` None: fingers fully open."""
        hand = self.hand
        n_back = int(np.ceil(self.approach_distance / 0.02)) if self.approach_distance > 0 else 0
        bad = np.zeros(len(poses), bool)
        for j in range(n_back + 1):
            shifted = poses.copy()
            if j:
                shifted[:, :3, 3] -= (j * self.approach_distance / n_back) * poses[:, :3, 2]
            if needed_widths is None:
                bad |= hand_collides(grid, shifted, hand, inflate=0.5 * self.surface_spacing)
            else:
                bad |= hand_collides(grid, shifted, hand, needed_widths, self.finger_margin,
                                     inflate=0.5 * self.surface_spacing)
        return bad

    def _grasp_depth(self, points_W, poses) -> np.ndarray:
        """How far (m) the object reaches along the approach inside each closing region: the
        z_G extent of its points there. A grasp that only pinches a tip or an edge (a wedge's
        apex, a box's top rim) has almost none, and squeezes the object out."""
        indptr, idx = closing_region_points(points_W, poses, self.hand)
        depth = np.zeros(len(poses))
        if not len(idx):
            return depth
        counts = np.diff(indptr)
        owner = np.repeat(np.arange(len(poses)), counts)
        z = np.einsum("nk,nk->n", points_W[idx] - poses[owner, :3, 3], poses[owner, :3, 2])
        has = counts > 0
        starts = indptr[:-1][has]  # CSR runs are contiguous, so reduceat gives per-grasp extremes
        depth[has] = np.maximum.reduceat(z, starts) - np.minimum.reduceat(z, starts)
        return depth

    def _alien_between(self, points_W, point_object, i, poses, widths) -> np.ndarray:
        """True where points of objects other than ``i`` lie between the pre-shaped fingers."""
        other = point_object != i
        if not other.any() or not len(poses):
            return np.zeros(len(poses), bool)
        pts = points_W[other]
        indptr, idx = closing_region_points(pts, poses, self.hand)
        if not len(idx):
            return np.zeros(len(poses), bool)
        owner = np.repeat(np.arange(len(poses)), np.diff(indptr))
        y = np.einsum("nk,nk->n", pts[idx] - poses[owner, :3, 3], poses[owner, :3, 1])
        inside = np.abs(y) < 0.5 * widths[owner]
        out = np.zeros(len(poses), bool)
        out[owner[inside]] = True
        return out

    def _scores(self, poses: np.ndarray, z_contact: np.ndarray, needed_width: np.ndarray,
                friction: np.ndarray) -> np.ndarray:
        """Scores in [0, 1] of grasps X_WG (N, 4, 4).

        - verticality: (z_G . down - cos(cone)) / (1 - cos(cone)): 1 straight down, 0 at the
          cone's edge;
        - centred: 1 - |z_c| / pad_half_depth: contacts at the pads' mid-depth score 1;
        - width: 1 - needed / (max_aperture - 2 finger_margin): 1 for a thin object, 0 when the
          margins just fit;
        - friction: (cos - cos(atan mu)) / (1 - cos(atan mu)) of the worse contact's normal to
          the contact line: 1 for opposing normals along it.
        """
        down = poses[:, :3, 2] @ _DOWN_W
        vertical = np.clip((down - self._cos_approach) / max(1.0 - self._cos_approach, 1e-9), 0, 1)
        centred = np.clip(1.0 - np.abs(z_contact) / self.pad_half_depth, 0, 1)
        room = self.hand.max_aperture - 2.0 * self.finger_margin
        width = np.clip(1.0 - needed_width / room, 0, 1)
        fric = np.clip((friction - self._cos_cone) / max(1.0 - self._cos_cone, 1e-9), 0, 1)
        return 0.4 * vertical + 0.2 * centred + 0.2 * width + 0.2 * fric

    def _select(self, poses: np.ndarray, scores: np.ndarray, group: np.ndarray) -> np.ndarray:
        """Indices of the kept grasps, best first: best per group, no near-duplicates, top K."""
        order = np.lexsort((-scores, group))
        first = np.ones(len(order), bool)
        first[1:] = group[order][1:] != group[order][:-1]
        best = order[first]
        best = best[np.argsort(-scores[best], kind="stable")]
        cos_nms = math.cos(math.radians(self.nms_angle_deg))
        kept: list[int] = []
        for j in best:
            if len(kept) >= self.max_grasps_per_object:
                break
            if kept:
                k = np.asarray(kept)
                near = np.linalg.norm(poses[k, :3, 3] - poses[j, :3, 3], axis=1) <= self.nms_distance
                same_z = poses[k, :3, 2] @ poses[j, :3, 2] >= cos_nms
                same_y = np.abs(poses[k, :3, 1] @ poses[j, :3, 1]) >= cos_nms
                if np.any(near & same_z & same_y):
                    continue
            kept.append(int(j))
        return np.asarray(kept, dtype=np.int64)


__all__ = ["OracleGraspPlanner"]


class OracleDetector(GraspDetector):
    """Ground-truth grasps: antipodal and collision-free on the true meshes and poses.

    It ignores the cloud and plans on the objects it is given (the detector system passes those
    still on the table). A reference for the learned detectors, and the way to test the motion
    stack without perception. Its surface samples and seeds come from a random stream that
    continues from call to call (``random_stream``): pass ``rng`` to ``detect``.
    """

    name = "oracle"
    random_stream = True
    reads_ground_truth = True

    def __init__(self, hand, *, max_grasps_per_object: int = 20, approach_cone_deg: float = 60.0,
                 friction_coefficient: float = 0.5, seed: int = 0):
        self._planner = OracleGraspPlanner(hand, max_grasps_per_object=max_grasps_per_object,
                                           approach_cone_deg=approach_cone_deg,
                                           friction_coefficient=friction_coefficient, seed=seed)
        self.seed = int(seed)

    def detect(self, observation: Observation, rng: np.random.Generator | None = None) -> Grasps:
        if observation.ground_truth is None:
            raise DetectorError("the oracle detector needs ground-truth objects in the observation")
        objects = [(o.mesh, np.asarray(o.X_WO, float), o.name) for o in observation.ground_truth]
        if not objects:
            return Grasps.empty("C")
        rng = np.random.default_rng(self.seed) if rng is None else rng
        grasps_W = self._planner.plan(objects, observation.table_z, rng=rng)
        X_CW = np.linalg.inv(np.asarray(observation.X_WC, float))
        return grasps_W.transformed(X_CW, "C").sorted_by_score()
