"""hazard_bringup: ``hazard run`` starts the node graph and reports the paper study."""
