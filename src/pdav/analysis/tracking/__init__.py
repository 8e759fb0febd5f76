"""The tracking case: the paper's metrics and spectra of a run, the analytic torque lines,
the actuator demand.
"""
