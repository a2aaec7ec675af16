"""RoboSeg application: command line, configuration loading, trial runner, visualisation and reports."""
