"""Global flows and basins: the saddle's stable manifold, convergence maps on the sphere,
the basin under a torque limit.
"""
