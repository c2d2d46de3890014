"""A worker process of ``mav transfer --jobs N`` (``python -m mav.transfer.worker``).

Reads a ``Plan`` as one JSON line on stdin, then one epoch task a line (``compare.tasks``), and
answers each with one JSON line on stdout: the epoch's ``EpochRow``, or ``{"error": "..."}`` for a
problem the user can cause (then it stops). JSON both ways: no pickle.
"""

from __future__ import annotations

import json
import os
import sys

from mav.shared.errors import MavError, one_line


def main() -> int:
    from mav.transfer.compare import Flyer, Plan, row_dict

    # the answers get a descriptor of their own; anything else written to stdout (a library's
    # console lines) goes to stderr and cannot break a JSON line
    out = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    try:
        flyer = Flyer(Plan.model_validate_json(sys.stdin.readline()))
        for line in sys.stdin:
            out.write(json.dumps(row_dict(flyer.fly(json.loads(line)))) + "\n")
            out.flush()
    except (MavError, ValueError) as e:
        out.write(json.dumps({"error": one_line(e)}) + "\n")
        out.flush()
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
