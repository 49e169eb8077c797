"""MCAP bags of the hazard-guidance graph (rosbag2 Jazzy conventions; design.md section 4)."""
