"""The XLA settings the suite compiles with: LLVM's cheap passes. Compilation, not solving,
is most of the suite's time, and these settings about halve it (a rao2021 solve: 34 s to
compile with the defaults, 18 s with these, measured together at load ~2) with the same
IEEE operations (the rao2021 tips agree bit for bit). The test process sets them in
conftest.py; `subprocess_env` gives them to the notebooks, benchmark smoke runs and
other subprocesses, whose results are checked, not their compile times. The test of the
command line's caches compiles as a user's run would (it times a second run against
the first)."""

import os

FLAGS = "--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true"


def with_flags(existing: str | None) -> str:
    """`existing` XLA flags (None: none) followed by the suite's."""
    return " ".join(filter(None, [existing, FLAGS]))


def subprocess_env(**overrides) -> dict:
    """The environment for a subprocess of the suite: this one's, `overrides`, and the
    suite's XLA flags after any `XLA_FLAGS` already set."""
    env = dict(os.environ, **overrides)
    env["XLA_FLAGS"] = with_flags(env.get("XLA_FLAGS"))
    return env
