"""Background jobs and run services the behaviour tree polls (plain Python: no py_trees here)."""
