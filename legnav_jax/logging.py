"""Host-side training logs: terminal progress lines, ``metrics.jsonl`` and TensorBoard.

Nothing here runs under jit; the training loop hands over one dict of scalars per
iteration. ``metrics.jsonl`` gets one JSON object per logged iteration with ``step``
(environment steps), ``iteration`` and ``time`` (seconds since the run started) plus
every metric, which is what the sweep notebook plots. Non-finite values are written as
``null``; so are the ``episode/*`` means of an iteration in which no episode ended.
"""

from __future__ import annotations

import json
import math
import re
import sys
import time
from pathlib import Path
from typing import Any, TextIO

from tensorboardX import SummaryWriter

_UNITS = (("G", 1e9), ("M", 1e6), ("k", 1e3))  # progress lines' number suffixes


def _human(n: float) -> str:
    for unit, scale in _UNITS:
        if abs(n) >= scale:
            return f"{n / scale:.1f}{unit}"
    return f"{n:.0f}"


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = int(seconds)
    return f"{seconds // 3600}:{seconds % 3600 // 60:02d}:{seconds % 60:02d}"


def progress_line(step: int, total_steps: int, sps: float, metrics: dict[str, float]) -> str:
    """One terminal line: steps, steps/s, success, SPL, return, ETA."""
    eta = (total_steps - step) / sps if sps > 0 else math.inf

    def value(key: str, width: int) -> str:
        v = metrics.get(key, math.nan)
        return f"{v:{width}.3f}" if math.isfinite(v) else "-".rjust(width)

    return (
        f"[{_human(step):>7}/{_human(total_steps)} {100 * step / max(total_steps, 1):3.0f}%] "
        f"{_human(sps):>6} steps/s  success {value('episode/success', 5)}  "
        f"SPL {value('episode/spl', 5)}  "
        f"return {value('episode/return', 7)}  "
        f"episodes {metrics.get('episode/count', 0):.0f}  ETA {_duration(eta)}"
    )


_SCALES = {"": 1.0, **dict(_UNITS)}
_NUMBER = r"(-?[0-9.]+)([kMG]?)"
_PROGRESS = re.compile(
    rf"^\[\s*{_NUMBER}/\S+\s+\d+%\]\s+{_NUMBER} steps/s\s+success\s+(\S+)\s+SPL\s+(\S+)"
    r"\s+return\s+(\S+)\s+episodes (\d+)"
)
_HEADER = re.compile(r"^training .*: (\d+) envs x (\d+) steps on ")
_STOPPED = re.compile(r"^stopping at iteration (\d+):")


def read_progress_log(path: str | Path) -> dict[str, Any]:
    """The learning curve in a terminal log of ``python -m legnav_jax.train``.

    For runs whose ``metrics.jsonl`` is gone: the log holds the header line, a
    ``progress_line`` every few iterations and, for a time-boxed run, the iteration it
    stopped at. A printed step has one decimal of its unit (0.1M above a million); it is
    rounded to the nearest whole iteration, which is exact while that rounding is under
    half an iteration (below 1G steps at the GPU preset's 524,288 steps per iteration)
    and approximate otherwise.

    Returns:
      ``steps_per_iteration`` (envs x rollout steps, from the header), ``last_iteration``
      (where the run stopped; the last printed iteration if the log does not say) and
      ``records``: per printed line ``iteration``, ``step`` (iteration x
      steps_per_iteration), ``episode/success``, ``episode/spl``, ``episode/return`` (NaN
      where the line shows a dash), ``episode/count`` and ``perf/sps``.
    """
    steps_per_iteration = None
    records: list[dict[str, float]] = []
    stopped = None
    for line in Path(path).read_text().splitlines():
        if (m := _HEADER.match(line)) and steps_per_iteration is None:
            steps_per_iteration = int(m[1]) * int(m[2])
        elif m := _STOPPED.match(line):
            stopped = int(m[1])
        elif m := _PROGRESS.match(line):
            if steps_per_iteration is None:
                raise ValueError(
                    f"{path}: a progress line comes before the 'training ...: "
                    "N envs x T steps' header, so its iterations are unknown"
                )
            printed = float(m[1]) * _SCALES[m[2]]
            iteration = max(1, round(printed / steps_per_iteration))
            records.append(
                {
                    "iteration": iteration,
                    "step": iteration * steps_per_iteration,
                    "perf/sps": float(m[3]) * _SCALES[m[4]],
                    **{
                        key: (math.nan if text == "-" else float(text))
                        for key, text in zip(
                            ("episode/success", "episode/spl", "episode/return"),
                            m.groups()[4:7],
                            strict=True,
                        )
                    },
                    "episode/count": float(m[8]),
                }
            )
    if not records:
        raise ValueError(f"{path} has no progress lines of python -m legnav_jax.train")
    return {
        "steps_per_iteration": steps_per_iteration,
        "last_iteration": stopped if stopped is not None else records[-1]["iteration"],
        "records": records,
    }


def without_empty_episode_means(values: dict[str, float]) -> dict[str, float]:
    """``episode/*`` means set to NaN when no episode ended in the iteration.

    The trainer's means are 0 then (a sum over no episodes); logged as they are, they
    would draw false dips to zero into every learning curve.
    """
    if values.get("episode/count", 1.0) > 0:
        return values
    return {
        k: (math.nan if k.startswith("episode/") and k != "episode/count" else v)
        for k, v in values.items()
    }


class RunLogger:
    """Writes a run's metrics to the terminal, ``metrics.jsonl`` and TensorBoard.

    Args:
      run_dir: the run directory (created).
      total_steps: the run's step budget, for the progress percentage and ETA.
      print_every: print a progress line every this many iterations.
      stream: where progress lines go (default: sys.stdout at the time of printing).
      tensorboard: also write TensorBoard event files in ``run_dir / "tb"``.
    """

    def __init__(
        self,
        run_dir: str | Path,
        total_steps: int,
        print_every: int = 1,
        stream: TextIO | None = None,
        tensorboard: bool = True,
    ):
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.total_steps = total_steps
        self.print_every = max(1, print_every)
        self.stream = stream
        self._jsonl = open(self.run_dir / "metrics.jsonl", "a")  # noqa: SIM115
        self._tb = SummaryWriter(str(self.run_dir / "tb")) if tensorboard else None
        self._start = time.perf_counter()

    def log(self, iteration: int, step: int, metrics: dict[str, Any]) -> None:
        """Records the metrics of one iteration (values convertible to float)."""
        values = without_empty_episode_means({k: float(v) for k, v in metrics.items()})
        record = {
            "iteration": int(iteration),
            "step": int(step),
            "time": time.perf_counter() - self._start,
        }
        record.update({k: (v if math.isfinite(v) else None) for k, v in values.items()})
        self._jsonl.write(json.dumps(record) + "\n")
        self._jsonl.flush()
        if self._tb is not None:
            for name, value in values.items():
                if math.isfinite(value):
                    self._tb.add_scalar(name, value, step)
        if iteration % self.print_every == 0:
            line = progress_line(step, self.total_steps, values.get("perf/sps", 0.0), values)
            self.message(line)

    def message(self, text: str) -> None:
        print(text, file=self.stream or sys.stdout, flush=True)

    def close(self) -> None:
        self._jsonl.close()
        if self._tb is not None:
            self._tb.close()


def read_jsonl(path: str | Path) -> list[dict[str, Any]]:
    """The records of a ``metrics.jsonl`` file, in order."""
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]
