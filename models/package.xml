<?xml version="1.0"?>
<package format="2">
  <name>qd_models</name>
  <version>0.1.0</version>
  <description>UR5 (CB3), Robotiq 2F-85 with wrist camera, the scene (table, pedestal, floor and clutter box: models/scene) and trained weights for the QD grasping stack.</description>
  <maintainer email="dev@qd-stack.invalid">qd-stack</maintainer>
  <license>BSD-3-Clause</license>
</package>
