"""The XLA settings the suite compiles with: LLVM's cheap passes, the CPU backend's older
elemental emitters instead of its fusion emitters, and one LLVM module per program (no
parallel codegen split, which on two shared cores only adds work). Compilation, not
solving, is most of the suite's time. The first two flags about halve it (a rao2021
solve: 34 s to compile with the defaults, 18 s with them, measured together at load ~2);
the last two take about a quarter off the rest (tests/transforms/test_gradients.py and
tests/models/test_rod_integration.py: 402 s of CPU with the first two, 305 s with all
four, on 2026-12-20). The results agree to rounding: the rao2021 tips and gradients are
the same to the bit, but two programs (a batched and an unbatched solve) may round their
last bits differently, so a test compares them to a tolerance, not bit for bit. The test process sets them in conftest.py; `subprocess_env` gives them to the
notebooks, benchmark smoke runs and other subprocesses, whose results are checked, not
their compile times. The test of the command line's caches compiles as a user's run would
(it times a second run against the first)."""

import os

FLAGS = (
    "--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true"
    " --xla_cpu_use_fusion_emitters=false --xla_cpu_parallel_codegen_split_count=1"
)


def with_flags(existing: str | None) -> str:
    """`existing` XLA flags (None: none) followed by the suite's."""
    return " ".join(filter(None, [existing, FLAGS]))


def subprocess_env(**overrides) -> dict:
    """The environment for a subprocess of the suite: this one's, `overrides`, and the
    suite's XLA flags after any `XLA_FLAGS` already set."""
    env = dict(os.environ, **overrides)
    env["XLA_FLAGS"] = with_flags(env.get("XLA_FLAGS"))
    return env
