<?xml version="1.0"?>
<!-- Lets Drake's PackageMap resolve package://handover_drake_models/... offline. -->
<package format="2">
  <name>handover_drake_models</name>
  <version>0.1.0</version>
  <description>Arm, gripper, hand mount and object models of handover_drake.</description>
  <maintainer email="maintainers@handover-drake.invalid">handover_drake maintainers</maintainer>
  <license>MIT</license>
</package>
