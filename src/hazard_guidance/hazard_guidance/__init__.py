"""hazard_guidance: accumulated mass, mixed guidance policy and health as a ROS 2 node."""
