"""The ``hsoc`` subcommands, one module each; ``hsoc/cli.py`` assembles them."""
