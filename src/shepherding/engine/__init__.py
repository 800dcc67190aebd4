"""The step engine: Numba kernels over a batch of environments and an obvious NumPy reference."""
