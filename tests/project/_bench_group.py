"""Runs several benchmarks' `--quick` paths one after another in this one process, so
that the programs they share (the same jitted solves of the same robot, at the same
shapes) compile once: `python _bench_group.py WORKDIR NAME [NAME ...]`.

For each NAME it calls `benchmarks/bench_NAME.py`'s `main(["--quick", "--out",
WORKDIR/bench_NAME.json])` with its output in `WORKDIR/bench_NAME.out`, and writes
`WORKDIR/bench_NAME.status.json`: the exit status (0; a `SystemExit`'s code; 1 and the
traceback for any other exception) and the seconds it took. A failure does not stop the
benchmarks after it.
"""

import contextlib
import importlib
import json
import sys
import time
import traceback
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"


def run(workdir: Path, name: str) -> None:
    status = {"name": name, "returncode": 0, "error": ""}
    t0 = time.perf_counter()
    with open(workdir / f"bench_{name}.out", "w") as out, contextlib.redirect_stdout(out):
        try:
            module = importlib.import_module(f"bench_{name}")
            module.main(["--quick", "--out", str(workdir / f"bench_{name}.json")])
        except SystemExit as e:
            code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
            status.update(returncode=code, error="" if code == 0 else f"SystemExit: {e.code}")
        except BaseException:
            status.update(returncode=1, error=traceback.format_exc())
    status["seconds"] = time.perf_counter() - t0
    (workdir / f"bench_{name}.status.json").write_text(json.dumps(status))


def main(argv: list[str]) -> None:
    workdir, names = Path(argv[0]), argv[1:]
    sys.path.insert(0, str(BENCHMARKS))
    for name in names:
        run(workdir, name)


if __name__ == "__main__":
    main(sys.argv[1:])
