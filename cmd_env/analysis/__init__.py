"""Analysis of the CMD model: controllability, accessibility, PFL indices, steady states.

Imports sympy lazily (only the accessibility computations need it).
"""
