"""The shepherding models, as small Numba functions over one environment's arrays.

``elfiqi``: the paper's proposed model (SPEC §3). ``strombom``: the 2014 baseline (SPEC §2).
``engine.layout.MODEL_IDS`` maps model names to the ids ``engine.kernels.step_env`` dispatches on.
"""
