"""The models, one folder each: a flock (how the sheep move), the model's own dog strategy, their parameters
and their NumPy reference. ``elfiqi``: the paper's proposed model (docs/model.md#elfiqi); ``strombom``: the
2014 baseline (docs/model.md#strombom). :mod:`shepherding.registry` maps names to them."""
