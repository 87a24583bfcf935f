"""rsk.cli: the `rsk` command line; each sub-command parses, calls one library function, renders, exits."""
