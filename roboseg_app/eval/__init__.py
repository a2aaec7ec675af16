"""The evaluation suite (``roboseg eval``): the SPEC's experiments reproduced in the twin, and one report.

- :mod:`~roboseg_app.eval.plan`: the plan format; :mod:`~roboseg_app.eval.runner`: ``run_eval``.
- :mod:`~roboseg_app.eval.recordings`: scans recorded once per (object, seed), resampling, re-derived hand-eye.
- :mod:`~roboseg_app.eval.replay`: deterministic, re-voting and live-paced replays through the mapper service.
- experiments: :mod:`~roboseg_app.eval.segmentation`, :mod:`~roboseg_app.eval.geometry`,
  :mod:`~roboseg_app.eval.grasping`, :mod:`~roboseg_app.eval.trials`, :mod:`~roboseg_app.eval.profile`.
- report: :mod:`~roboseg_app.eval.aggregate` (tables), :mod:`~roboseg_app.eval.plots`, :mod:`~roboseg_app.eval.report`.
"""
