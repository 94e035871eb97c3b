from espijax.cli import entry

entry()
