"""python -m gendgrl.report DIR... (same as gendgrl-report)."""

from gendgrl.report import main

main()
