"""One module per `roguesim` sub-command; each defines `add_parser(subparsers)` and `run(args)`."""
