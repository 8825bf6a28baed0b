<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>moransac_ros</name>
  <version>0.1.0</version>
  <description>
    Multi-Object RANSAC: plane instance segmentation of cluttered tabletop scenes from RGB-D,
    with suction-grasp planning for a UR5. Ships the pure-Python core library moransac_core and
    the ROS 2 nodes segmenter, grasp_planner and replay.
  </description>
  <maintainer email="moransac@example.com">moransac developers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS 2: what the nodes import and the launch file runs. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <!-- TF of the grasp planner: without it the node says so and publishes none. -->
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>rviz2</exec_depend>
  <!-- Python, by rosdep key. Not in rosdep, installed with pip (README, "ROS 2 from apt"):
       torch, open3d, PyMaxflow, fpsample, rosbags, onnxruntime and onnx (optional),
       ur_rtde (a real UR5 only). -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-sklearn</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
