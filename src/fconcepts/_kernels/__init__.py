"""Private numba kernels. They take and return arrays, scalars and named tuples of them (the
bundles of :mod:`fconcepts._kernels.bundles`); see the public API."""
