"""robomemory parsers."""
