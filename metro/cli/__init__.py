"""metro's command line: a thin Typer layer over the Python API. Entry point: metro.cli.app:main."""
