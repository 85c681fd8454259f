"""The ride model: parameters, the numba kernel and its in-kernel laws, roads, scenarios, metrics,
the batched engine (imports only ridegym.core).
"""
