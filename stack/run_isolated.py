"""Isolated objects: the paper's second robot experiment, in simulation.

Each object of the set is put alone on the table, in up to four configurations: one to three
lying (its most probable stable poses other than upright, at least 45 deg apart in which way is
up) and one upright (as modelled, z of the object up, when that is a probable stable pose). Each
configuration is a round of the clutter cycle with one object: observe from the wrist camera,
grasp, lift, drop off the table; the round ends when the object is gone, or after
``planner.max_attempts_factor`` attempts (the ``isolated`` scenario: 2), or when no grasp is found
(``planner.max_empty_observations`` looks in a row).

Prints the results table (attempts, successes, grasp success rate) with per-category and
per-configuration rows, and writes the results JSON (the clutter run's keys, protocol
"isolated", each round with its ``configuration``) and an ``.rrd`` recording.

Example:
  python -m stack.run_isolated --objects 15 --results out/isolated.json --rrd out/isolated.rrd
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from stack.run_clutter import (add_executor_args, check_object_set, format_table, print_outputs,
                               report_failed_rounds, summarize)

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


def run(scenario, *, objects: int = 15, seed: int = 0, max_lying: int = 3, rrd: str | None = None,
        results_path: str | None = None, quiet: bool = False, resume: bool = False, workers: int = 1,
        ray_address: str | None = None) -> dict:
    """Every configuration of ``objects`` objects of the scenario's set (drawn with ``seed``
    from the robot experiments' instance stream), one round each, in this process or, with
    ``workers > 1`` or ``ray_address``, in parallel (:func:`stack.run_clutter.run_sweep`). With
    ``resume``, the configurations already in ``results_path`` are kept and not run again."""
    from stack.objects import make_object_set
    from stack.objects.sets import LOOP_STREAM
    from stack.run_clutter import resumed_rounds, run_sweep
    from systems.scene import table_top

    models = make_object_set(scenario.objects.object_set, objects, seed, stream=LOOP_STREAM)
    configs = [(o, label, R) for o in models for label, R in configurations(o.mesh, max_lying=max_lying)]
    kept: list[dict] = []
    if resume:
        kept, rrd = resumed_rounds(results_path, scenario, [seed] * len(configs), rrd, "isolated")
        if any((r["object"], r["configuration"]) != (configs[r["round"]][0].name, configs[r["round"]][1])
               for r in kept):
            raise ValueError(f"--resume: {results_path} holds other configurations than this run's")
    jobs = []
    for k, (obj, label, R) in enumerate(configs):
        X_WO = place(obj.mesh, R, table_top(scenario).center_xy, np.random.default_rng([seed, 7, k]))
        jobs.append((k, seed, ([obj], [X_WO]), {"configuration": label, "object": obj.name}))
    return run_sweep(scenario, jobs, kept=kept, rrd=rrd, results_path=results_path, workers=workers,
                     ray_address=ray_address, quiet=quiet, desc="isolated configurations",
                     summarize_fn=lambda rounds, wall: _summary(rounds, wall, scenario))


def _summary(rounds, wall_s, scenario) -> dict:
    results = summarize(rounds, wall_s, scenario, scenario.detector.name, protocol="isolated")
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


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", help="scenario yaml file (default: scenarios/clutter.yaml)")
    parser.add_argument("--scenario-name", default="isolated", help="which scenario of the file (default: 'isolated')")
    parser.add_argument("--scenario-text", default="{}", help="yaml overrides, e.g. '{planner: {lift_height: 0.25}}'")
    parser.add_argument("--detector", help="grasp detector: qd (default), qd-rot, qd-gc, gpd or oracle")
    parser.add_argument("--objects", type=int, default=15, help="how many objects of the set (default 15)")
    parser.add_argument("--max-lying", type=int, default=3, help="lying configurations per object, at most (default 3)")
    parser.add_argument("--object-set", help="a named object set or a directory of meshes")
    parser.add_argument("--seed", type=int, default=0, help="seed of the object draw and placements (default 0)")
    parser.add_argument("--rrd", default="out/isolated.rrd", help="rerun recording to write ('' for none)")
    parser.add_argument("--results", default="out/isolated_results.json", help="results JSON to write ('' for none)")
    parser.add_argument("--resume", action="store_true",
                        help="keep the configurations already in --results (a killed run) and run the rest")
    add_executor_args(parser, "configurations")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    import logging

    logging.getLogger("drake").setLevel(logging.WARNING)

    from systems.scenario import ScenarioError, load_scenario, validate_scenario

    try:
        scenario = load_scenario(filename=args.scenario, scenario_name=args.scenario_name,
                                 scenario_text=args.scenario_text)
        if args.detector:
            scenario.detector.name = args.detector
        if args.object_set:
            scenario.objects.object_set = args.object_set
        scenario.objects.count = 1
        validate_scenario(scenario)
        if args.objects < 1 or args.max_lying < 0 or args.workers < 1:
            raise ScenarioError("--objects and --workers must be >= 1 and --max-lying >= 0")
        check_object_set(scenario.objects.object_set)
    except (ScenarioError, ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        results = run(scenario, objects=args.objects, seed=args.seed, max_lying=args.max_lying,
                      rrd=args.rrd or None, results_path=args.results or None, quiet=args.quiet,
                      resume=args.resume, workers=args.workers, ray_address=args.ray_address)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(format_isolated(results))
    print_outputs(args.rrd, args.results, results)
    return report_failed_rounds(results)


if __name__ == "__main__":
    sys.exit(main())
