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
# The rest of the hand, in G (z_G = z_robotiq_base - 0.150): the chassis, the camera bracket and
# the wrist camera's housing, the collision geometry of robotiq_base in robotiq_2f85.sdf other
# than the palm. A cylinder's size is [diameter, diameter, length], its axis along z_G.
body:
  - {name: chassis, shape: cylinder, center: [0.0, 0.0, -0.100], size: [0.075, 0.075, 0.100]}
  - {name: camera_bracket, shape: box, center: [0.0505, 0.0, -0.127], size: [0.041, 0.030, 0.014]}
  - {name: camera, shape: box, center: [0.085, 0.0, -0.1195], size: [0.028, 0.119, 0.029]}
