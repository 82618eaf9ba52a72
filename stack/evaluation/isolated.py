"""The isolated-object protocol: each object alone on the table, lying and upright.

Each object of the set is put alone near the table's centre, turned by a random yaw, in up to
four configurations (:func:`configurations`): one to three lying (its most probable stable poses
other than upright, at least 45 deg apart in which way is up) and one upright (as modelled, z of
the object up, when that is a probable stable pose). Each configuration is one round of the
pick cycle (``systems.pick_loop.isolated_rounds``).
"""
from __future__ import annotations

import numpy as np

from stack.evaluation.loop import format_table, summarize

# A lying configuration's up direction (in the object frame) differs from upright's and from
# the other lying ones' by at least this; rarer stable poses than MIN_PROBABILITY are skipped.
MIN_UP_ANGLE_DEG = 45.0
MIN_PROBABILITY = 0.02
UPRIGHT_TOLERANCE_DEG = 20.0


def configurations(mesh, *, max_lying: int = 3, upright: bool = True) -> list[tuple[str, np.ndarray]]:
    """The object's configurations: ``[(label, R_WO)]``, up to ``max_lying`` lying ones then
    the upright one; ``label`` is ``"lying0"``, ``"lying1"``, ... or ``"upright"``.

    Stable poses come from :meth:`trimesh.Trimesh.compute_stable_poses` (the probability that a
    drop in a random orientation comes to rest in each). An object with none of them probable
    enough (a sphere: every pose is one) gets its upright configuration only.
    """
    transforms, probs = mesh.compute_stable_poses(n_samples=1)
    order = np.argsort(-np.asarray(probs))
    ups = [np.asarray(transforms[i])[:3, :3].T @ [0.0, 0.0, 1.0] for i in order]  # up, in O
    cos_min = np.cos(np.radians(MIN_UP_ANGLE_DEG))
    is_upright = [u[2] >= np.cos(np.radians(UPRIGHT_TOLERANCE_DEG)) for u in ups]
    upright_stable = any(up and probs[i] >= MIN_PROBABILITY for i, up in zip(order, is_upright))
    out, chosen = [], [np.array([0.0, 0.0, 1.0])]
    for i, u, up in zip(order, ups, is_upright):
        if len(out) >= max_lying or probs[i] < MIN_PROBABILITY:
            break
        if up or any(u @ c > cos_min for c in chosen):
            continue
        chosen.append(u)
        out.append((f"lying{len(out)}", np.asarray(transforms[i])[:3, :3]))
    if upright and (upright_stable or not out):
        out.append(("upright", np.eye(3)))
    return out


def place(mesh, R_WO: np.ndarray, table_center_xy, rng: np.random.Generator, *,
          max_offset: float = 0.03) -> np.ndarray:
    """X_WO resting 1 mm above the table top (z = 0), turned by a random yaw, its centre within
    ``max_offset`` of the table centre."""
    yaw = rng.uniform(-np.pi, np.pi)
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ R_WO
    X = np.eye(4)
    X[:3, :3] = R
    z = -(np.asarray(mesh.vertices) @ R.T)[:, 2].min() + 0.001
    X[:3, 3] = [*(np.asarray(table_center_xy, float) + rng.uniform(-max_offset, max_offset, 2)), z]
    return X


def summarize_isolated(rounds, wall_s, **run) -> dict:
    """The results JSON of an isolated-object run: :func:`stack.evaluation.loop.summarize`'s
    (``run``: its keyword arguments but the protocol) with ``per_configuration`` (upright /
    lying) and ``configurations``."""
    results = summarize(rounds, wall_s, protocol="isolated", **run)
    per_config: dict[str, dict] = {}
    for r in rounds:
        kind = "upright" if r["configuration"] == "upright" else "lying"
        c = per_config.setdefault(kind, {"configurations": 0, "attempts": 0, "successes": 0, "removed": 0})
        c["configurations"] += 1
        c["attempts"] += len(r["attempts"])
        c["successes"] += r["successes"]
        c["removed"] += r["removed"]
    for c in per_config.values():
        c["grasp_success_rate"] = c["successes"] / c["attempts"] if c["attempts"] else None
    results["per_configuration"] = per_config
    results["configurations"] = len(rounds)
    return results


def format_isolated(results: dict) -> str:
    """The clutter table (one row per configuration) plus the upright / lying rows."""
    text = format_table(results)
    lines = [f"{'config':>10} {'configs':>8} {'attempts':>8} {'successes':>9} {'GSR %':>6} {'removed':>7}"]
    for kind, c in sorted(results["per_configuration"].items()):
        rate = "  n/a" if c["grasp_success_rate"] is None else f"{100 * c['grasp_success_rate']:5.1f}"
        lines.append(f"{kind:>10} {c['configurations']:>8} {c['attempts']:>8} {c['successes']:>9} "
                     f"{rate:>6} {c['removed']:>7}")
    return text + "\n" + "\n".join(lines)
