"""`python train.py ...` from the repository root (same as the `gendgrl-train` console script)."""

from gendgrl.train import main

if __name__ == "__main__":
    main()
