# Wrist depth camera on the 2F-85 bracket: a Structure-sensor-like 640x480 depth camera.
# Its body frame is robotiq_2f85::camera_optical (Drake camera convention: +z looks out,
# +x right, +y down in the image); see README.md for where it sits and why.
width: 640             # pixels
height: 480            # pixels
fov_x_deg: 58.0        # horizontal field of view (Structure sensor: 58 x 45 deg); square
                       # pixels, so fov_y = 2 atan(tan(29 deg) * 480 / 640) = 45.2 deg
depth_min: 0.1         # m, nearer returns are invalid (the real sensor's is ~0.4 m; kept low
                       # so the table is seen from a gripper ~0.3 m above it)
depth_max: 2.0         # m, farther returns are invalid
parent_frame: robotiq_2f85::camera_optical
