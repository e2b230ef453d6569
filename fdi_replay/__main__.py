"""``python -m fdi_replay`` runs the CLI."""

from fdi_replay.cli import console_main

console_main()
