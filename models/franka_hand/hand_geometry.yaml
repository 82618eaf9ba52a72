# The Franka Hand (Franka Emika Panda gripper) as the grasp detector sees it (see
# stack/geometry/hand.py for the frame and boxes). Every number and where it comes from:
# models/franka_hand/README.md. Not simulated: the station in systems/ is the Robotiq 2F-85.
name: franka_hand
finger_width: 0.0152    # m, finger thickness along the closing axis: the rubber fingertip box, 15.2 mm
outer_diameter: 0.1104  # m, = 0.080 max aperture (stroke 2 x 0.040) + 2 * finger_width
finger_depth: 0.0185    # m, pad length along the approach: the rubber fingertip box, 18.5 mm
hand_height: 0.0175     # m, pad width along x_G: the rubber fingertip box, 17.5 mm
palm_depth: 0.0282      # m, chosen: from the pads back to the hand housing's underside (66 mm from the flange)
min_aperture: 0.0       # m, the pads touch when fully closed (finger joints at 0)
z_tool0_to_G: 0.1034    # m, flange (panda_hand) to panda_hand_tcp, the centre between the pads
