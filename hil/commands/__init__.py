"""One module per ``espsim`` subcommand: its ``DESCRIPTION``, ``add_arguments(parser)`` and the
``run(args)`` it sets as the parser's ``func``; arguments and printing only."""
