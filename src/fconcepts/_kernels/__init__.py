"""Private numba kernels. They take and return arrays and scalars only; see the public API."""
