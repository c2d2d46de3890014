"""``python -m mav``: the same as the ``mav`` command."""

from mav.cli import main

if __name__ == "__main__":
    main()
