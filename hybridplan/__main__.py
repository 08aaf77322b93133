"""`python -m hybridplan`: the command line."""

from hybridplan.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
