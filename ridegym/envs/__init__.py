"""The Gymnasium env, the vector env, episodes, features, evaluation, simulate() and suites
(imports ridegym.physics and ridegym.core).
"""
