"""`python collect.py ...` from the repository root (same as the `gendgrl-collect` console script)."""

from gendgrl.collect import main

if __name__ == "__main__":
    main()
