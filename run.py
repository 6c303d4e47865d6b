"""Entry point: ``python run.py [overrides]`` (same as the ``intphys`` console script)."""

from intphys.cli import main

if __name__ == "__main__":
    main()
