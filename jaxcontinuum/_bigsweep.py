"""Moved to `jaxcontinuum._sweep`; re-exported here until `jaxcontinuum/__init__.py`
imports `sweep`, `load_sweep` and `auto_chunk_size` from there."""

from ._sweep import auto_chunk_size as auto_chunk_size, load_sweep as load_sweep, sweep as sweep
