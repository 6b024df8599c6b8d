"""Imported by pytest before any test module: takigi first, so that its numba vector-width
setting (takigi.simd, read by numba once at its import) applies to every test process
whichever test module's `import numba` comes first."""

import takigi  # noqa: F401
