"""One module per ``mousepose`` subcommand; see ``mousepose.cli.COMMANDS``."""
