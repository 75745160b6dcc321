"""The control core: geometry, features, interaction matrices, estimates, gains, the law,
tasks and the servo, and the paper's analysis tools.

The core depends on NumPy and SciPy only; it imports nothing else of the package (a test
checks this), so a robot can run it without the simulator or the acoustics.
"""
