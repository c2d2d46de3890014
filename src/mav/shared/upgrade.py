"""``python -m mav.shared.upgrade FILE...``: rewrite individual files in the current format.

Values are unchanged (a file replays exactly as before); the output is byte-stable: a file already
in the current format is left as it is, so running the command twice changes nothing the second time.
"""

from __future__ import annotations

import sys

from mav.shared.errors import MavError, report
from mav.shared.individual import VERSION, upgrade_file


def main(argv: list[str] | None = None) -> int:
    """Upgrade every file named; 2 on the first file that is not an individual file."""
    paths = sys.argv[1:] if argv is None else argv
    if not paths:
        print("usage: python -m mav.shared.upgrade FILE...  (rewrites individual files in the current format)",
              file=sys.stderr)
        return 2
    try:
        for p in paths:
            print(f"{p}: {f'upgraded to format {VERSION}' if upgrade_file(p) else f'already format {VERSION}'}")
    except MavError as e:
        return report(e)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
