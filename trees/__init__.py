"""py_trees behaviours and tree builders for RoboSeg task runs."""
