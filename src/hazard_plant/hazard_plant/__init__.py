"""hazard_plant: the simulated true process, vehicles and sensors as a ROS 2 node."""
