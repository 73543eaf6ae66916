import jax

# float64 is the reference precision of the library (README: "Precision").
jax.config.update("jax_enable_x64", True)
