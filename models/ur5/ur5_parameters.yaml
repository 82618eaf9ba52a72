# The UR5 (CB3): every number the arm is made of, read by models/ur5/make_ur5_urdf.py (which
# writes ur5.urdf) and by stack/motion/ur5.py (kinematics, IK, limits). README.md beside this
# file says where each came from. Units: metres, radians, seconds, kilograms, newton metres.

# Universal Robots' published standard DH table (alpha in units of pi/2: 1 = pi/2).
dh_d: [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823]
dh_a: [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0]
dh_alpha_half_pi: [1, 0, 0, 1, -1, 0]
joints: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
links: [base_link, shoulder_link, upper_arm_link, forearm_link, wrist_1_link, wrist_2_link, wrist_3_link]
# kg, per link (base first): UR's data sheet / ur_description.
masses: [4.0, 3.7, 8.393, 2.275, 1.219, 1.219, 0.1879]
# +- this on every joint, rad (the real arm's +-360 deg).
position_limit_turns: 1.0
# rad/s on every joint (data sheet: 180 deg/s; 3.15 as in ur_description).
velocity_limit: 3.15
# rad/s^2 on every joint. UR publishes none; a gentle default for a simulated arm (the teach
# pendant's default joint acceleration is 80 deg/s^2 = 1.4 rad/s^2, the controller allows more).
acceleration_limit: 4.0
# N m: base, shoulder, elbow 150; wrists 28 (data sheet).
effort_limits: [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]
