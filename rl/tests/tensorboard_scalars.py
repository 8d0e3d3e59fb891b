"""Prints every scalar of a TensorBoard log folder as JSON, read with TensorBoard's own reader.

    python tensorboard_scalars.py RUN/tensorboard

One JSON object: {"scalars": [[tag, step, value, wall_time], ...]}, every tag's events in
the order EventAccumulator keeps them (size_guidance 0: all of them, no reservoir sampling).
Used by rl/tests/tensorboard.rs to check delayrl's event files against metrics.jsonl.
"""

import json
import sys

from tensorboard.backend.event_processing.event_accumulator import EventAccumulator


def main() -> None:
    acc = EventAccumulator(sys.argv[1], size_guidance={"scalars": 0})
    acc.Reload()
    rows = []
    for tag in sorted(acc.Tags()["scalars"]):
        for e in acc.Scalars(tag):
            rows.append([tag, e.step, e.value, e.wall_time])
    json.dump({"scalars": rows}, sys.stdout)


if __name__ == "__main__":
    main()
