# The Robotiq 2F-85 as the grasp detector sees it (see stack/geometry/hand.py for the frame and boxes).
# Checked against robotiq_2f85.sdf by tests/systems/test_gripper_model.py.
name: robotiq_2f85
finger_width: 0.010     # m, finger thickness along the closing axis (docs/DESIGN.md)
outer_diameter: 0.105   # m, = 0.085 max aperture + 2 * finger_width
finger_depth: 0.045     # m, finger length along the approach (pad 37.5 mm + tip)
hand_height: 0.022      # m, pad width along x_G (docs/DESIGN.md: pads about 22 mm wide)
palm_depth: 0.0275      # m, palm box behind the fingers (the linkage region, z_tool0 0.100-0.1275)
min_aperture: 0.0       # m, the pads touch when fully closed
z_tool0_to_G: 0.150     # m, flange to closing-region centre along the flange z axis
