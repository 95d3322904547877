"""`python -m imlectl`: the same as the `imlectl` command."""

from imlectl.cli import main

main()
