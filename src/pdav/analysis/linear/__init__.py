"""Linear models and exponents: the paper's linearization eq:mat, state-space models, true
exponents (Floquet), stability over the spin, the nutation estimate.
"""
