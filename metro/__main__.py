"""``python -m metro`` runs the command line."""

from metro.cli.app import main

main()
