"""Behaviours of the RoboSeg task tree."""
