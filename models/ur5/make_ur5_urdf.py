"""Writes ``ur5.urdf`` (UR5 CB3) from its DH parameters; run ``python make_ur5_urdf.py``.

Every number comes from ``ur5_parameters.yaml``; ``ur5.urdf`` beside this file is this script's output and is
committed so that nothing needs to run before the model can be loaded. README.md says where
the numbers come from.

Frame convention (see README.md): the frame of link i (i = 1..6) is DH frame i-1 rotated by
q_i about its z axis, so the joint i axis is that link's z axis through its origin, and the
constant transform from link i to the joint i+1 origin is Tz(d_i) Tx(a_i) Rx(alpha_i).
base_link is DH frame 0 (z up) and tool0 is DH frame 6, so FK(tool0 in base_link) equals the
plain DH product with zero offsets (q_urdf == q_dh).
"""
from __future__ import annotations

import math
from pathlib import Path

import yaml

# ---- The arm's numbers: ur5_parameters.yaml (stack/motion/ur5.py reads the same file) -----
_P = yaml.safe_load((Path(__file__).resolve().parent / "ur5_parameters.yaml").read_text())
D = [float(x) for x in _P["dh_d"]]
A = [float(x) for x in _P["dh_a"]]
ALPHA = [k * math.pi / 2 for k in _P["dh_alpha_half_pi"]]
JOINTS = list(_P["joints"])
LINKS = list(_P["links"])
MASSES = [float(x) for x in _P["masses"]]   # kg
Q_LIMIT = float(_P["position_limit_turns"]) * 2.0 * math.pi   # rad, +-
V_MAX = float(_P["velocity_limit"])                            # rad/s, every joint
EFFORT = [float(x) for x in _P["effort_limits"]]               # N m

GREY = "0.75 0.75 0.77 1"
BLUE = "0.30 0.50 0.75 1"

# Cylinders per link, in that link's frame: (radius, z-axis direction "x"|"y"|"z",
# centre (x, y, z), length, colour). Lateral offsets along the parallel shoulder/elbow/wrist-1
# axes follow the real arm (ur_description: upper arm 0.13585, forearm 0.01615 off the base
# axis) -- they do not change the kinematics because they lie along the joint axes.
SHAPES = {
    "base_link": [(0.075, "z", (0.0, 0.0, 0.020), 0.040, GREY)],
    "shoulder_link": [
        (0.060, "z", (0.0, 0.0, 0.095), 0.100, BLUE),        # pan housing, z in [0.045, 0.145]
        (0.055, "y", (0.0, -0.0375, D[0]), 0.075, BLUE),     # towards the lift housing (-y)
    ],
    "upper_arm_link": [
        (0.060, "z", (0.0, 0.0, 0.135), 0.110, BLUE),        # shoulder-lift housing
        (0.045, "x", (-0.2125, 0.0, 0.135), 0.305, GREY),    # tube, x in [-0.365, -0.06]
        (0.055, "z", (A[1], 0.0, 0.135), 0.110, BLUE),       # elbow housing
    ],
    "forearm_link": [
        (0.050, "z", (0.0, 0.0, 0.020), 0.110, BLUE),        # elbow housing, z in [-0.035, 0.075]
        (0.040, "x", (-0.205, 0.0, 0.016), 0.310, GREY),     # tube, x in [-0.36, -0.05]
    ],
    "wrist_1_link": [(0.045, "z", (0.0, 0.0, 0.0175), 0.105, BLUE)],      # z in [-0.035, 0.07]
    "wrist_2_link": [(0.045, "z", (0.0, 0.0, 0.0025), 0.095, BLUE)],      # z in [-0.045, 0.05]
    "wrist_3_link": [
        (0.045, "z", (0.0, 0.0, 0.0125), 0.115, BLUE),       # z in [-0.045, 0.07]
        (0.0375, "z", (0.0, 0.0, 0.07615), 0.0123, GREY),    # flange disc up to z = d6
    ],
}

_RPY = {"x": (0.0, math.pi / 2, 0.0), "y": (math.pi / 2, 0.0, 0.0), "z": (0.0, 0.0, 0.0)}


def _f(v) -> str:
    return " ".join(f"{x:.10g}" if abs(x) > 1e-15 else "0" for x in v)


def mass_properties(shapes, mass):
    """COM and inertia about the COM (link frame) of the union of solid cylinders, uniform
    density scaled to ``mass`` (overlaps counted twice: the model is approximate anyway)."""
    vols = [math.pi * r * r * h for r, _, _, h, _ in shapes]
    total = sum(vols)
    com = [sum(v * c[k] for v, (_, _, c, _, _) in zip(vols, shapes)) / total for k in range(3)]
    inertia = [[0.0] * 3 for _ in range(3)]
    for v, (r, axis, c, h, _) in zip(vols, shapes):
        m = mass * v / total
        i_axial = 0.5 * m * r * r
        i_trans = m * (3 * r * r + h * h) / 12.0
        k = "xyz".index(axis)
        diag = [i_trans] * 3
        diag[k] = i_axial
        d = [c[j] - com[j] for j in range(3)]
        dd = sum(x * x for x in d)
        for i in range(3):
            for j in range(3):
                inertia[i][j] += (diag[i] if i == j else 0.0) + m * ((dd if i == j else 0.0) - d[i] * d[j])
    return com, inertia


def link_xml(name, mass) -> str:
    shapes = SHAPES[name]
    com, inertia = mass_properties(shapes, mass)
    out = [f'  <link name="{name}">',
           "    <inertial>",
           f'      <origin xyz="{_f(com)}" rpy="0 0 0"/>',
           f'      <mass value="{mass}"/>',
           f'      <inertia ixx="{inertia[0][0]:.6g}" ixy="{inertia[0][1]:.6g}" '
           f'ixz="{inertia[0][2]:.6g}" iyy="{inertia[1][1]:.6g}" '
           f'iyz="{inertia[1][2]:.6g}" izz="{inertia[2][2]:.6g}"/>',
           "    </inertial>"]
    for k, (r, axis, c, h, colour) in enumerate(shapes):
        geo = f'<cylinder radius="{r}" length="{h}"/>'
        origin = f'<origin xyz="{_f(c)}" rpy="{_f(_RPY[axis])}"/>'
        out += [f'    <visual name="{name}_visual_{k}">', f"      {origin}",
                f"      <geometry>{geo}</geometry>",
                f'      <material name="{name}_mat_{k}"><color rgba="{colour}"/></material>',
                "    </visual>",
                f'    <collision name="{name}_collision_{k}">', f"      {origin}",
                f"      <geometry>{geo}</geometry>", "    </collision>"]
    out.append("  </link>")
    return "\n".join(out)


def joint_origin(i):
    """Origin of joint i+1 (i = 0..5) in the frame of link i: Tz(d_i) Tx(a_i) Rx(alpha_i)
    for i >= 1; identity for joint 1 in base_link. Returns (xyz, rpy)."""
    if i == 0:
        return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    j = i - 1
    return (A[j], 0.0, D[j]), (ALPHA[j], 0.0, 0.0)


def build() -> str:
    parts = ['<?xml version="1.0"?>',
             "<!-- Generated by make_ur5_urdf.py from the UR5 (CB3) DH table; do not edit by",
             "     hand, change the script and rerun it. base_link = DH frame 0 (z up),",
             "     tool0 = DH frame 6 (z out of the flange), q_urdf == q_dh. -->",
             '<robot name="ur5">']
    for name, mass in zip(LINKS, MASSES):
        parts.append(link_xml(name, mass))
    parts.append('  <link name="tool0"/>')
    for i, joint in enumerate(JOINTS):
        xyz, rpy = joint_origin(i)
        parts += [f'  <joint name="{joint}" type="revolute">',
                  f'    <parent link="{LINKS[i]}"/>', f'    <child link="{LINKS[i + 1]}"/>',
                  f'    <origin xyz="{_f(xyz)}" rpy="{_f(rpy)}"/>',
                  '    <axis xyz="0 0 1"/>',
                  f'    <limit lower="{-Q_LIMIT:.10g}" upper="{Q_LIMIT:.10g}" '
                  f'velocity="{V_MAX}" effort="{EFFORT[i]}"/>',
                  "  </joint>"]
    parts += ['  <joint name="wrist_3_link-tool0_fixed_joint" type="fixed">',
              '    <parent link="wrist_3_link"/>', '    <child link="tool0"/>',
              f'    <origin xyz="{_f((A[5], 0.0, D[5]))}" rpy="{_f((ALPHA[5], 0.0, 0.0))}"/>',
              "  </joint>"]
    for joint in JOINTS:
        act = joint.replace("_joint", "_motor")
        parts += [f'  <transmission name="{joint}_trans">',
                  "    <type>transmission_interface/SimpleTransmission</type>",
                  f'    <joint name="{joint}">',
                  "      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>",
                  "    </joint>",
                  f'    <actuator name="{act}">',
                  "      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>",
                  "      <mechanicalReduction>1</mechanicalReduction>",
                  "    </actuator>",
                  "  </transmission>"]
    parts.append("</robot>")
    return "\n".join(parts) + "\n"


def main() -> None:
    path = Path(__file__).resolve().parent / "ur5.urdf"
    path.write_text(build())
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
