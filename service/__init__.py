"""robomemory service."""
