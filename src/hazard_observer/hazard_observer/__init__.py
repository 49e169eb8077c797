"""hazard_observer: the Galerkin Luenberger estimator (eq. (5)) as a ROS 2 node."""
