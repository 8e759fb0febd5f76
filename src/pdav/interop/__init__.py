"""pdav and other engines: the scenario's plant as MJCF, eq:u driving a MuJoCo model, and the
cross-check of the two (issue 22). MuJoCo is an optional dependency (``pip install
"pdav[mujoco]"``); :mod:`pdav.interop.mjcf` writes the model without it."""
