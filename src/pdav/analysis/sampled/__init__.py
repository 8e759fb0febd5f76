"""Sampled-data and implementation: the sampled loop's stability, saturation and noise, the
report's implementing numbers, the C export in the loop.
"""
