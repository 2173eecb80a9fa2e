"""Measuring a caster's parameters and calibrating the model to recordings.

- :mod:`.records`: reading swings and shimmy records (bags, CSV), writing parameter files;
- :mod:`.swivel`: c_A and mu_theta from a free swing of the swivel pendulum rig;
- :mod:`.calibrate`: the caster model fitted to a recorded shimmy.
"""
