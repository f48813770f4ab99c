<?xml version="1.0"?>
<package format="2">
  <name>mm_drake</name>
  <version>0.1.0</version>
  <description>
    Models of the Wang et al. macro-micro robot: the 5-DOF macro arm, the 3-DOF micro
    manipulator with its spindle, and the work pieces. Generated from mm_drake.params by
    `python -m mm_drake.models`; load them as package://mm_drake/macro/macro.urdf etc.
  </description>
  <maintainer email="mm_drake@example.com">mm_drake</maintainer>
  <license>BSD-3-Clause</license>
</package>
