"""Follow one object in the hand through a stretch of a clutter round: why did it slip?

    ./venv-run python tools/probe_attempt.py --seed 1 --object obj09_book --start 13 --end 22.5 \\
        [--detector oracle] [--scenario-name pile] [--scenario-text YAML] [--period 0.02] \\
        [--out out/probe.npz]

Runs the round of ``--seed`` (``systems.pick_loop.run_round``, stopped at ``--end`` s) and, every
``--period`` s from ``--start`` on, prints the cycle's mode, the object's position in the gripper's
base frame (mm) and how far it has turned there since ``--start`` (deg), the opening (mm), and for
each pad touching the object: its squeeze (N), the contact area (mm^2), the number of contact
polygons, the deepest pressure as a fraction of the pad's hydroelastic modulus (1 = pressed to the
pad's mid-plane, where a compliant box's pressure stops growing) and the moment about the patch's
centroid (N m); then ("also:") every other geometry the object touches, with its force (N): the
table, a neighbour, a finger's link, the gripper's body. The samples go to ``--out`` (npz). The
object's name and the attempt's times are in the round's results JSON (``run_clutter --results``:
``object``, ``t_start``, ``t_end``).
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from systems.pick_loop import run_round
from systems.scenario import ScenarioError, load_scenario


class PadProbe:
    """The ``watch`` of :func:`run_round`: samples the object and its pad contacts."""

    def __init__(self, target: str, start: float, period: float, print_every: int,
                 show_vectors: bool = False):
        self.target, self.start, self.period, self.print_every = target, start, period, print_every
        self.show_vectors = show_vectors
        self.rows, self._R0, self._n = [], None, 0

    def __call__(self, station, context, mode) -> None:
        t = context.get_time()
        if t < self.start - 1e-9:
            return
        plant, sg = station.plant, station.scene_graph
        names = [o.name for o in station.objects]
        if self.target not in names:
            raise SystemExit(f"probe: no object {self.target!r} in this round; it has {names}")
        body = station.object_bodies[names.index(self.target)]
        pc = plant.GetMyContextFromRoot(context)
        base = plant.GetBodyByName("robotiq_base", station.gripper)
        X_BO = plant.CalcRelativeTransform(pc, base.body_frame(), body.body_frame())
        R = X_BO.rotation().matrix()
        self._R0 = R if self._R0 is None else self._R0
        turned = np.degrees(np.arccos(np.clip((np.trace(self._R0.T @ R) - 1) / 2, -1, 1)))
        width = station.hand.max_aperture - 2 * plant.GetPositions(pc, station.gripper)[0]
        inspector = sg.model_inspector()
        contacts = plant.get_contact_results_output_port().Eval(pc)
        pads, touching, vectors = {}, {}, {}
        X_BW = plant.CalcRelativeTransform(pc, base.body_frame(), plant.world_frame())
        for i in range(contacts.num_hydroelastic_contacts()):
            info = contacts.hydroelastic_contact_info(i)
            s = info.contact_surface()
            ids = (s.id_M(), s.id_N())
            pad = [g for g in ids if inspector.GetName(g).endswith("_pad_collision")]
            other = [g for g in ids if inspector.GetName(g).startswith(self.target + "::")]
            if other and not pad:   # the target against anything but a pad (a finger's link, the body)
                name = inspector.GetName(next(g for g in ids if g not in other))
                touching[name] = touching.get(name, 0.0) + np.linalg.norm(info.F_Ac_W().translational())
            if not pad or not other:
                continue
            E = inspector.GetProximityProperties(pad[0]).GetProperty("hydroelastic", "hydroelastic_modulus")
            p_max = max(s.poly_e_MN().EvaluateAtVertex(v) for v in range(s.poly_mesh_W().num_vertices()))
            side = inspector.GetName(pad[0]).split("::")[-1].split("_")[0]
            F = info.F_Ac_W()
            # the force on the object, in B (F_Ac_W acts on the body of geometry M)
            f_B = X_BW.rotation().matrix() @ (F.translational() * (1.0 if s.id_M() in other else -1.0))
            vectors[side] = (f_B, X_BW.multiply(s.centroid()))
            pads[side] = (np.linalg.norm(F.translational()), s.total_area() * 1e6, s.num_faces(), p_max / E,
                          np.linalg.norm(F.rotational()))
        for i in range(contacts.num_point_pair_contacts()):
            info = contacts.point_pair_contact_info(i)
            names = [inspector.GetName(g) for g in (info.point_pair().id_A, info.point_pair().id_B)]
            mine = [n.startswith(self.target + "::") for n in names]
            if any(mine) and not all(mine):
                name = names[mine.index(False)]
                touching[name] = touching.get(name, 0.0) + np.linalg.norm(info.contact_force())
        row = [t, *(X_BO.translation() * 1e3), turned, width * 1e3]
        for side in ("left", "right"):
            row += list(pads.get(side, (0.0, 0.0, 0, 0.0, 0.0)))
        self.rows.append(row)
        if self._n % self.print_every == 0:
            pad_text = "  ".join(f"{side}: {f:5.1f} N {a:6.1f} mm2 {n:3d} faces p/E {p:4.2f} M {m:5.3f}"
                                 for side, (f, a, n, p, m) in sorted(pads.items())) or "no pad contact"
            if self.show_vectors:
                g_B = X_BW.rotation().matrix() @ np.array([0.0, 0.0, -1.0])
                pad_text += f"  gravity_B {np.round(g_B, 2)}" + "".join(
                    f"  {side}: f_B {np.round(f, 2)} N at {np.round(c * 1e3, 1)} mm"
                    for side, (f, c) in sorted(vectors.items()))
            if touching:
                pad_text += "  also: " + ", ".join(f"{n.split('::')[-1]} {f:.1f} N"
                                                   for n, f in sorted(touching.items()))
            print(f"{t:7.2f} {str(mode).split('.')[-1]:13s} p_BO {np.round(X_BO.translation() * 1e3, 1)} mm "
                  f"turned {turned:5.2f} deg  width {width * 1e3:5.2f} mm  {pad_text}", flush=True)
        self._n += 1


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    parser.add_argument("--seed", type=int, required=True, help="the round's seed")
    parser.add_argument("--object", required=True, help="the object to follow, e.g. obj09_book")
    parser.add_argument("--start", type=float, required=True, help="simulated time to start sampling, s")
    parser.add_argument("--end", type=float, required=True, help="simulated time to stop the round, s")
    parser.add_argument("--detector", default="oracle")
    parser.add_argument("--scenario-name", default=None,
                        help="a scenario of the default file other than 'default', e.g. pile")
    parser.add_argument("--scenario-text", default="{}", help="yaml overrides of the scenario")
    parser.add_argument("--period", type=float, default=0.02, help="sampling period, s (default 0.02)")
    parser.add_argument("--print-every", type=int, default=5, help="print every Nth sample (default 5)")
    parser.add_argument("--out", default=None, help="npz file for the samples")
    parser.add_argument("--vectors", action="store_true",
                        help="also print gravity and each pad's force on the object, and where it acts, in B")
    args = parser.parse_args(argv)
    if not 0 <= args.start < args.end:
        parser.error("need 0 <= --start < --end")
    try:
        scenario = load_scenario(scenario_name=args.scenario_name, scenario_text=args.scenario_text)
    except ScenarioError as e:
        print(f"probe: {e}", file=sys.stderr)
        return 2
    scenario.detector.name = args.detector
    scenario.random_seed = args.seed
    scenario.max_sim_time = args.end
    probe = PadProbe(args.object, args.start, args.period, args.print_every, args.vectors)
    record = run_round(scenario, 0, args.seed, watch=probe)
    for a in record["attempts"]:
        print(f"attempt {a['attempt']}: {a['object']} t {a['t_start']:.2f}-{a['t_end']:.2f} s: "
              f"{'success' if a['success'] else a['failure_reason']}")
    if args.out:
        per_pad = ("force_N", "area_mm2", "faces", "p_over_E", "moment_Nm")
        columns = (["t", "x_mm", "y_mm", "z_mm", "turned_deg", "width_mm"]
                   + [f"{side}_{k}" for side in ("left", "right") for k in per_pad])
        np.savez(args.out, samples=np.array(probe.rows), columns=np.array(columns))
        print(f"samples: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
