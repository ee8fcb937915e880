"""Metrics: pure functions over arrays (no log reading, no EKF, no controller here).

``tracking``: the paper's Table I errors against the reference over a steady-state window, plus
along-track / cross-track / heading errors. ``estimation``: errors of odometry sources against
ground truth (evo's APE translation RMSE among them). ``windows``: the steady-state window rules.
``table``: Table I from several runs. ``gates``: ``E_x>0.05`` checks for CI.
"""
