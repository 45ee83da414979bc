"""The ``reloc`` subcommands: one module each with ``HELP`` (one line), ``configure_parser(parser)`` and
``run(args) -> int`` that builds the stage's config, calls its ``main(cfg) -> Path`` and prints the path."""
