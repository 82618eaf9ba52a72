# The fixed scene around the robot, for Drake's model directives (LoadModelDirectives /
# ProcessModelDirectives): the table, the robot's pedestal and the floor, each welded to the
# world. W: origin on the table top, z up; the UR5's base_link is welded at W's origin (by the
# station, before these are added). Where the numbers come from: README.md.
directives:
- add_model:
    name: table
    file: package://qd_models/scene/table.sdf
- add_weld:
    parent: world
    child: table::table
    X_PC:
      translation: [0.5, 0.0, 0.0]
- add_model:
    name: pedestal
    file: package://qd_models/scene/pedestal.sdf
- add_weld:
    parent: world
    child: pedestal::pedestal
    X_PC:
      translation: [0.0, 0.0, -0.001]
- add_model:
    name: floor
    file: package://qd_models/scene/floor.sdf
- add_weld:
    parent: world
    child: floor::floor
    X_PC:
      translation: [0.0, 0.0, -0.75]
