import os

import jax

# float64 is the reference precision of the library (README: "Precision").
jax.config.update("jax_enable_x64", True)

# The command line turns on JAX's persistent compilation cache (and equinox's NaN mode
# for runtime checks, which the cache needs). Tests call `cli.main` in-process: keep both
# off here, so no test depends on, or leaves behind, state in ~/.cache. Subprocesses
# inherit this; the test of the cache sets its own directory.
os.environ["JAXCONTINUUM_CACHE_DIR"] = ""
