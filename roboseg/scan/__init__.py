"""Scan planning (viewpoints on a spherical cap), and recording / replay of scans."""
