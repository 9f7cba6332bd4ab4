<?xml version="1.0"?>
<package format="2">
  <name>dart_drake</name>
  <version>0.1.0</version>
  <description>Models of the dart_drake dual-arm tray station: xArm7, tray, objects.</description>
  <maintainer email="dart_drake@example.org">dart_drake</maintainer>
  <license>BSD-3-Clause</license>
</package>
