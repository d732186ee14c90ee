"""``choreo-studio``: the desktop studio (not built yet)."""
import sys


def main() -> int:
    print("choreo-studio: the desktop studio is not built yet; use the 'choreo' command line", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
