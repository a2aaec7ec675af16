"""Run reports and trial tables/charts."""
