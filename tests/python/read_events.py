"""Reads a TensorBoard event file with TensorBoard's own reader, for
tests/it/tensorboard.rs.

Usage: read_events.py EVENT_FILE OUT.json

OUT.json: {"scalars": {tag: [[step, value], ...]}} in file order, as
tensorboard 2.20's EventAccumulator loads them (its record reader checks
both CRCs of every record and stops at a damaged or truncated one), and
"version": the file_version of its first event.
"""

import json
import sys
import warnings

warnings.filterwarnings("ignore")

from tensorboard.backend.event_processing import event_file_loader  # noqa: E402


def main():
    path, out = sys.argv[1], sys.argv[2]
    scalars, version = {}, None
    # The raw loader, not EventAccumulator: it keeps every event in file
    # order, without the accumulator's sampling or its purging of steps
    # that go back.
    for event in event_file_loader.LegacyEventFileLoader(path).Load():
        if event.HasField("file_version"):
            version = event.file_version
        for v in event.summary.value:
            scalars.setdefault(v.tag, []).append([event.step, v.simple_value])
    with open(out, "w") as f:
        json.dump({"scalars": scalars, "version": version}, f)


if __name__ == "__main__":
    main()
