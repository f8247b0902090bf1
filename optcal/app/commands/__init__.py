"""The ``optcal`` subcommands, a module per group of jobs: arguments and runs."""
